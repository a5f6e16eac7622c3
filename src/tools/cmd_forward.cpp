// `fcmnet forward --weights W`: one team step. JSON on stdin, JSON on stdout.
//
// In:  {"observations": [n][obs_dim], "states": [n][state_dim] (optional: values),
//       "actor_memory": {"h": [n][H], "c": [n][H]}, "critic_memory": {...} (optional: zeros),
//       "greedy": true, "stochastic": false (binarizer), "apply_loss": false,
//       "loss_mask": [n][n] (channel, receiving position; 1 = lost), "order": [n],
//       "seed": 0, "episode": 0, "step": 0}
// Out: {"logits": [n][A], "actions": [n], "actor_memory": {...}, "order": [n],
//       "values": [n], "critic_memory": {...}}
// An actor-only file has no critic: "values" and "critic_memory" are left out even when "states"
// are given, and a note says so on stderr.
#include <cmath>
#include <iostream>
#include <iterator>
#include <nlohmann/json.hpp>

#include "command.h"
#include "fcmnet/core/policy.h"
#include "fcmnet/core/robot_step.h"
#include "fcmnet/core/weights_file.h"

namespace fcmnet::tools {
namespace {

using nlohmann::json;

[[noreturn]] void bad(const std::string& field, const std::string& what) {
  throw std::invalid_argument("input field '" + field + "': " + what);
}

/// A [rows][cols] matrix of finite numbers.
std::vector<float> matrix(const json& in, const std::string& field, int rows, int cols) {
  if (!in.is_array() || int(in.size()) != rows)
    bad(field, "expected an array of " + std::to_string(rows) + " rows");
  std::vector<float> out(size_t(rows) * cols);
  for (int r = 0; r < rows; ++r) {
    const json& row = in[r];
    const std::string f = field + "[" + std::to_string(r) + "]";
    if (!row.is_array() || int(row.size()) != cols)
      bad(f, "expected an array of " + std::to_string(cols) + " numbers");
    for (int k = 0; k < cols; ++k) {
      if (!row[k].is_number()) bad(f + "[" + std::to_string(k) + "]", "not a number");
      const double v = row[k].get<double>();
      if (!std::isfinite(v)) bad(f + "[" + std::to_string(k) + "]", "not finite");
      out[size_t(r) * cols + k] = static_cast<float>(v);
    }
  }
  return out;
}

json toJson(const float* v, int rows, int cols) {
  json out = json::array();
  for (int r = 0; r < rows; ++r)
    out.push_back(std::vector<float>(v + size_t(r) * cols, v + size_t(r + 1) * cols));
  return out;
}

bool boolField(const json& in, const char* name, bool def) {
  if (!in.contains(name)) return def;
  if (!in[name].is_boolean()) bad(name, "expected true or false");
  return in[name].get<bool>();
}

uint64_t uintField(const json& in, const char* name) {
  if (!in.contains(name)) return 0;
  if (!in[name].is_number_unsigned()) bad(name, "expected a non-negative integer");
  return in[name].get<uint64_t>();
}

void memory(const json& in, const char* name, int n, int H, std::vector<float>& h,
            std::vector<float>& c) {
  h.assign(size_t(n) * H, 0.f);
  c.assign(size_t(n) * H, 0.f);
  if (!in.contains(name)) return;
  const json& m = in[name];
  if (!m.is_object() || !m.contains("h") || !m.contains("c"))
    bad(name, "expected an object with h and c");
  for (auto it = m.begin(); it != m.end(); ++it)
    if (it.key() != "h" && it.key() != "c") bad(std::string(name) + "." + it.key(), "unknown key");
  h = matrix(m["h"], std::string(name) + ".h", n, H);
  c = matrix(m["c"], std::string(name) + ".c", n, H);
}

int runForward(Args& args) {
  const std::string path = args.requiredStr("weights");
  args.finish();
  const WeightsFile w = loadWeights(path);
  const ModelConfig& cfg = w.config;
  const int n = cfg.num_agents, H = cfg.hidden, A = cfg.num_actions;
  const std::string text((std::istreambuf_iterator<char>(std::cin)),
                         std::istreambuf_iterator<char>());
  const json in = json::parse(text, nullptr, false);
  if (in.is_discarded() || !in.is_object())
    throw std::invalid_argument("stdin is not a JSON object");
  static const char* known[] = {"observations", "states",     "actor_memory", "critic_memory",
                                "greedy",       "stochastic", "apply_loss",   "loss_mask",
                                "order",        "seed",       "episode",      "step"};
  for (auto it = in.begin(); it != in.end(); ++it) {
    bool ok = false;
    for (const char* k : known) ok = ok || it.key() == k;
    if (!ok) bad(it.key(), "unknown key");
  }
  if (cfg.privileged())
    throw std::invalid_argument(
        path + " is a privileged teacher (actor_input=" + toString(cfg.actor_input) +
        "), not a robot "
        "policy: `fcmnet eval` runs it in the arena");
  if (!in.contains("observations")) bad("observations", "missing");
  const std::vector<float> obs = matrix(in["observations"], "observations", n, cfg.obsDim());
  std::vector<float> ah, ac, ch, cc;
  memory(in, "actor_memory", n, H, ah, ac);
  memory(in, "critic_memory", n, H, ch, cc);
  const bool greedy = boolField(in, "greedy", true);
  const bool stochastic = boolField(in, "stochastic", false);
  const bool apply_loss = boolField(in, "apply_loss", false);
  const StepKey key{uintField(in, "seed"), uintField(in, "episode"), uintField(in, "step")};
  std::vector<int> order;
  if (in.contains("order")) {
    const json& o = in["order"];
    if (!o.is_array() || int(o.size()) != n)
      bad("order", "expected " + std::to_string(n) + " robots");
    std::vector<int> seen(n, 0);
    for (int i = 0; i < n; ++i) {
      if (!o[i].is_number_integer() || o[i].get<int64_t>() < 0 || o[i].get<int64_t>() >= n ||
          seen[o[i].get<int>()]++)
        bad("order", "must be a permutation of 0.." + std::to_string(n - 1));
      order.push_back(o[i].get<int>());
    }
  }
  std::vector<uint8_t> lost;
  if (in.contains("loss_mask")) {
    const std::vector<float> m = matrix(in["loss_mask"], "loss_mask", n, n);
    for (size_t q = 0; q < m.size(); ++q) {
      if (m[q] != 0.f && m[q] != 1.f) bad("loss_mask", "entries must be 0 or 1");
      lost.push_back(m[q] != 0.f);
    }
  }

  ActorModel actor(cfg, w.actor);
  TeamForward team(actor);
  std::vector<float> logits(size_t(n) * A), nh(size_t(n) * H), nc(size_t(n) * H);
  team.run(obs.data(), ah.data(), ac.data(), key, stochastic, apply_loss, logits.data(), nh.data(),
           nc.data(), order.empty() ? nullptr : order.data(), lost.empty() ? nullptr : lost.data());
  json out;
  out["logits"] = toJson(logits.data(), n, A);
  json actions = json::array();
  for (int i = 0; i < n; ++i)
    actions.push_back(greedy ? argmaxAction(&logits[size_t(i) * A], A)
                             : sampleAction(&logits[size_t(i) * A], A, actionUniform(key, i)));
  out["actions"] = actions;
  out["actor_memory"] = {{"h", toJson(nh.data(), n, H)}, {"c", toJson(nc.data(), n, H)}};
  out["order"] = std::vector<int>(team.workspace().order(0), team.workspace().order(0) + n);
  if (in.contains("states") && !w.has_critic) {
    matrix(in["states"], "states", n, cfg.stateDim());  // still checked
    std::cerr << "note: " << path
              << " is an actor-only file (no critic): values and critic_memory are omitted\n";
  } else if (in.contains("states")) {
    const std::vector<float> st = matrix(in["states"], "states", n, cfg.stateDim());
    const NetworkSpec cs = criticSpec(cfg);
    Network<float> critic(cs);
    Workspace<float> ws(cs, 1);
    std::vector<float> values(n), vh(size_t(n) * H), vc(size_t(n) * H);
    ForwardArgs<float> a;
    a.batch = 1;
    a.input = st.data();
    a.mem_h = ch.data();
    a.mem_c = cc.data();
    a.keys = &key;
    a.order = order.empty() ? nullptr : order.data();
    a.head = values.data();
    a.new_mem_h = vh.data();
    a.new_mem_c = vc.data();
    critic.forward(w.critic.data(), a, ws);
    out["values"] = values;
    out["critic_memory"] = {{"h", toJson(vh.data(), n, H)}, {"c", toJson(vc.data(), n, H)}};
  }
  std::cout << out.dump() << "\n";
  return 0;
}

FCMNET_COMMAND(
    {"forward",
     "one team step of a weight file: JSON in (stdin), JSON out",
     "--weights W < input.json\n"
     "  input: {\"observations\": [n][obs_dim], \"states\": [n][state_dim],\n"
     "          \"actor_memory\": {\"h\": [n][H], \"c\": [n][H]}, \"critic_memory\": {...},\n"
     "          \"greedy\": true, \"stochastic\": false, \"apply_loss\": false,\n"
     "          \"loss_mask\": [n][n] (channel, receiving position), \"order\": [n],\n"
     "          \"seed\": 0, \"episode\": 0, \"step\": 0}\n"
     "  output: logits, actions, actor_memory, order; values and critic_memory when states are\n"
     "  given and the file holds a critic (an actor-only file: omitted, with a note on stderr)",
     &runForward,
     {}});

}  // namespace
}  // namespace fcmnet::tools
