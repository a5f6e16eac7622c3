#pragma once
/// @file params.h
/// Start-up parameter reading for the nodes: every private (`~`) parameter is read once, checked
/// against its allowed range, and any parameter the node does not know is an error (a typo).
/// Errors are std::invalid_argument with the parameter's name, the value and what is allowed; the
/// node's main() turns them into ROS_FATAL and a non-zero exit.
///
/// Each node's options struct declares its parameters in one table (ParamTable, below): per
/// parameter its name, type, allowed range or choices, a one-line doc and the struct member it
/// fills. The default is the member's initialiser, written once in the struct: the table takes it
/// from a default-constructed struct. The reading, the range and choice checks and the reference
/// page's rows (docs/ros_api.md, tested against the tables by test_bridge_params_doc) all come
/// from the table; what relates several parameters stays code, as small named checks beside the
/// table (`fromParams` reads the table, then runs them).

#include <xmlrpcpp/XmlRpcValue.h>

#include <cstdint>
#include <functional>
#include <initializer_list>
#include <optional>
#include <set>
#include <sstream>
#include <stdexcept>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

namespace ros {
class NodeHandle;
}

namespace fcmnet::bridge {

/// One parameter of a node: a row of its options table (ParamTable::rows), and what the reader
/// records of what a node asked (ParamReader::specs). docs/ros_api.md is tested against the
/// tables, so defaults and ranges cannot drift.
struct ParamSpec {
  std::string name;
  std::string type;  ///< int | double | bool | string | list | topic
  /// The default as text (ints as std::to_string, doubles as `std::ostream <<` writes them, bools
  /// true / false, strings and choices as the word; "" for required values); a default that
  /// depends on other parameters: how it does (e.g. "true with ~team_key_file, else false").
  std::string def;
  bool has_range = false;
  double min = 0, max = 0;           ///< int / double
  std::vector<std::string> allowed;  ///< string choices (empty: any)
  bool required = false;
  std::string doc;     ///< one line: what it is for (tables only)
  std::string member;  ///< the options-struct member it fills, e.g. "arena.max_steps" (tables only)
};

/// A row of the page docs/ros_api.md for `spec`: `| `~name` | type | default | allowed | doc |`.
std::string markdownRow(const ParamSpec& spec);

class ParamReader {
 public:
  /// Reads all parameters under the private handle's namespace.
  explicit ParamReader(const ros::NodeHandle& private_nh);
  /// From an XML-RPC struct (what the parameter server returns for a namespace); `ns` is used in
  /// error messages only. For tests and for nodes that get parameters elsewhere.
  ParamReader(XmlRpc::XmlRpcValue params, std::string ns);

  int64_t integer(const std::string& name, int64_t def, int64_t min, int64_t max);
  double real(const std::string& name, double def, double min, double max);
  bool boolean(const std::string& name, bool def);
  /// `allowed` empty: any string.
  std::string str(const std::string& name, const std::string& def,
                  const std::vector<std::string>& allowed = {});
  /// A list of strings, or one string holding whitespace-separated items (convenient from a
  /// roslaunch argument); missing: `def`.
  std::vector<std::string> strList(const std::string& name,
                                   const std::vector<std::string>& def = {});
  /// A topic that can also be switched on or off: false -> "", true -> `on_value`, a string ->
  /// itself (empty = off); missing: `def`.
  std::string topicOrFlag(const std::string& name, const std::string& on_value,
                          const std::string& def = "");
  /// A value the user must choose: missing is an error.
  std::string requiredStr(const std::string& name);
  bool has(const std::string& name) const;

  /// Throws if a parameter was set that no accessor asked for.
  void finish() const;
  /// Every parameter asked for so far, in the order first asked, with its default and range.
  const std::vector<ParamSpec>& specs() const { return specs_; }

  /// Throws std::invalid_argument naming the parameter (with its namespace), the value and what is
  /// allowed; for the checks across parameters that a node makes after reading them.
  [[noreturn]] void fail(const std::string& name, const std::string& value,
                         const std::string& allowed) const;

 private:
  std::string valueText(const std::string& name) const;
  XmlRpc::XmlRpcValue params_;
  std::string ns_;
  std::set<std::string> used_;
  std::vector<ParamSpec> specs_;
  void record(ParamSpec spec);
};

/// The value of `values` that toString spells `s`; otherwise std::invalid_argument
/// "<field> = '<s>': must be one of <a|b|c>" (the form of the parse functions of
/// fcmnet/core/model_config.h). For the parse functions of the nodes' enums.
template <class E>
E parseEnumWord(std::string_view field, const std::string& s, std::initializer_list<E> values) {
  std::string allowed;
  for (const E e : values) {
    if (toString(e) == s) return e;
    allowed += (allowed.empty() ? "" : "|") + toString(e);
  }
  throw std::invalid_argument(std::string(field) + " = '" + s + "': must be one of " + allowed);
}

/// A member of an options struct, as a table row names it: how to reach it from the struct
/// (`get(options)` is a reference to it) and its path in the struct ("arena.max_steps").
template <class Get>
struct ParamField {
  Get get;
  std::string path;
};
template <class Get>
ParamField<Get> paramField(Get get, std::string path) {
  return {std::move(get), std::move(path)};
}
/// The member `inner` of the member `outer` (e.g. a group of rows shared by several nodes' tables).
template <class Outer, class Inner>
auto nestedField(ParamField<Outer> outer, ParamField<Inner> inner) {
  auto get = [ a = outer.get, b = inner.get ](auto& o) -> auto& {
    return b(a(o));
  };
  return paramField(get, outer.path.empty() ? inner.path : outer.path + "." + inner.path);
}

/// The member `path` of the table's options struct: FCMNET_PARAM_FIELD(arena.max_steps).
#define FCMNET_PARAM_FIELD(path) \
  ::fcmnet::bridge::paramField(  \
      [](auto& fcmnet_opts) -> auto& { return fcmnet_opts.path; }, #path)
/// The options struct itself (for nestedField: rows of a group whose members are the struct's).
#define FCMNET_PARAM_SELF       \
  ::fcmnet::bridge::paramField( \
      [](auto& fcmnet_opts) -> auto& { return fcmnet_opts; }, "")

namespace param_detail {
template <class T>
struct IsOptional : std::false_type {};
template <class T>
struct IsOptional<std::optional<T>> : std::true_type {};
inline std::string realText(double v) {
  std::ostringstream os;
  os << v;
  return os.str();
}
}  // namespace param_detail

/// A node's parameters, declared once: one row per parameter, in the order the node reads them.
/// `read` fills an options struct from a ParamReader, checking each value's type, range or
/// choice (with ParamReader's messages); a missing parameter keeps the member's default, the
/// value a default-constructed O has (required rows have none). The rows are what the reference
/// page documents (rows(), docs/ros_api.md).
template <class O>
class ParamTable {
 public:
  struct Row {
    ParamSpec spec;
    /// Reads the parameter into its member (or, missing, sets the member to its default).
    std::function<void(ParamReader&, O&)> read;
    /// The member's value as ParamSpec::def writes a default (an error message's value).
    std::function<std::string(const O&)> value;
  };

  /// An integer member (int, int64_t, uint64_t, ...) in [min, max].
  template <class G>
  ParamTable& integer(const std::string& name, ParamField<G> f, int64_t min, int64_t max,
                      std::string doc) {
    using T = Member<G>;
    static_assert(std::is_integral_v<T> && !std::is_same_v<T, bool>, "an integer member");
    const auto def = static_cast<int64_t>(f.get(defaults()));
    ParamSpec s = spec(name, "int", std::to_string(def), f, std::move(doc));
    s.has_range = true;
    s.min = double(min);
    s.max = double(max);
    return add(
        std::move(s),
        [name, g = f.get, def, min, max](ParamReader& p, O& o) {
          g(o) = static_cast<T>(p.integer(name, def, min, max));
        },
        [g = f.get](const O& o) { return std::to_string(g(o)); });
  }

  /// A double member in [min, max] (integers are accepted).
  template <class G>
  ParamTable& real(const std::string& name, ParamField<G> f, double min, double max,
                   std::string doc) {
    static_assert(std::is_same_v<Member<G>, double>, "a double member");
    const double def = f.get(defaults());
    ParamSpec s = spec(name, "double", param_detail::realText(def), f, std::move(doc));
    s.has_range = true;
    s.min = min;
    s.max = max;
    return add(
        std::move(s),
        [name, g = f.get, def, min, max](ParamReader& p, O& o) {
          g(o) = p.real(name, def, min, max);
        },
        [g = f.get](const O& o) { return param_detail::realText(g(o)); });
  }

  /// A bool member.
  template <class G>
  ParamTable& boolean(const std::string& name, ParamField<G> f, std::string doc) {
    static_assert(std::is_same_v<Member<G>, bool>, "a bool member");
    const bool def = f.get(defaults());
    return add(
        spec(name, "bool", def ? "true" : "false", f, std::move(doc)),
        [name, g = f.get, def](ParamReader& p, O& o) { g(o) = p.boolean(name, def); },
        [g = f.get](const O& o) { return std::string(g(o) ? "true" : "false"); });
  }

  /// A bool member whose default depends on the rows read before it: `def(options so far)`,
  /// documented as `def_text`. When the parameters the default depends on keep their defaults,
  /// `def` must give the member's own default (test_bridge_param_table holds it to that).
  template <class G>
  ParamTable& boolean(const std::string& name, ParamField<G> f, std::function<bool(const O&)> def,
                      std::string def_text, std::string doc) {
    static_assert(std::is_same_v<Member<G>, bool>, "a bool member");
    return add(
        spec(name, "bool", std::move(def_text), f, std::move(doc)),
        [name, g = f.get, def](ParamReader& p, O& o) { g(o) = p.boolean(name, def(o)); },
        [g = f.get](const O& o) { return std::string(g(o) ? "true" : "false"); });
  }

  /// A std::string member: any string.
  template <class G>
  ParamTable& string(const std::string& name, ParamField<G> f, std::string doc) {
    return choice(name, f, {}, std::move(doc));
  }

  /// A std::string member: one of `words` (empty: any string).
  template <class G>
  ParamTable& choice(const std::string& name, ParamField<G> f, std::vector<std::string> words,
                     std::string doc) {
    static_assert(std::is_same_v<Member<G>, std::string>, "a std::string member");
    const std::string def = f.get(defaults());
    ParamSpec s = spec(name, "string", def, f, std::move(doc));
    s.allowed = words;
    return add(
        std::move(s),
        [name, g = f.get, def, words](ParamReader& p, O& o) { g(o) = p.str(name, def, words); },
        [g = f.get](const O& o) { return std::string(g(o)); });
  }

  /// An enum member E, one of `values` (spelled as toString spells them, in the order an error
  /// lists them); a std::optional<E> member also takes "" (unset, listed first).
  template <class G, class E>
  ParamTable& enumChoice(const std::string& name, ParamField<G> f, std::initializer_list<E> values,
                         std::string doc) {
    using T = Member<G>;
    constexpr bool kOptional = param_detail::IsOptional<T>::value;
    static_assert(std::is_same_v<T, E> || std::is_same_v<T, std::optional<E>>,
                  "an enum member of the values' type, or a std::optional of it");
    std::vector<std::string> words;
    std::vector<E> vals(values);
    if constexpr (kOptional) words.emplace_back();
    for (const E e : vals) words.push_back(toString(e));
    const auto word = [](const T& v) -> std::string {
      if constexpr (kOptional)
        return v ? toString(*v) : std::string();
      else
        return toString(v);
    };
    const std::string def = word(f.get(defaults()));
    ParamSpec s = spec(name, "string", def, f, std::move(doc));
    s.allowed = words;
    return add(
        std::move(s),
        [name, g = f.get, def, words, vals](ParamReader& p, O& o) {
          const std::string w = p.str(name, def, words);  // one of words, or it threw
          if constexpr (kOptional)
            if (w.empty()) {
              g(o) = std::nullopt;
              return;
            }
          for (const E e : vals)
            if (toString(e) == w) g(o) = e;
        },
        [g = f.get, word](const O& o) { return word(g(o)); });
  }

  /// A std::vector<std::string> member: a list of strings, or one string of whitespace-separated
  /// items (ParamReader::strList).
  template <class G>
  ParamTable& list(const std::string& name, ParamField<G> f, std::string doc) {
    static_assert(std::is_same_v<Member<G>, std::vector<std::string>>, "a string-list member");
    const std::vector<std::string> def = f.get(defaults());
    return add(
        spec(name, "list", join(def), f, std::move(doc)),
        [name, g = f.get, def](ParamReader& p, O& o) { g(o) = p.strList(name, def); },
        [g = f.get](const O& o) { return join(g(o)); });
  }

  /// A std::string member holding a topic that can be switched on and off: true is `on_value`,
  /// false "" (ParamReader::topicOrFlag).
  template <class G>
  ParamTable& topicOrFlag(const std::string& name, ParamField<G> f, std::string on_value,
                          std::string doc) {
    static_assert(std::is_same_v<Member<G>, std::string>, "a std::string member");
    const std::string def = f.get(defaults());
    return add(
        spec(name, "topic", def, f, std::move(doc)),
        [name, g = f.get, def, on_value](ParamReader& p, O& o) {
          g(o) = p.topicOrFlag(name, on_value, def);
        },
        [g = f.get](const O& o) { return std::string(g(o)); });
  }

  /// The last row's parameter must be given (missing: "this parameter is required").
  ParamTable& required() {
    Row& r = rows_.back();
    r.spec.required = true;
    r.spec.def.clear();
    r.read = [name = r.spec.name, read = r.read](ParamReader& p, O& o) {
      if (!p.has(name)) p.requiredStr(name);  // throws
      read(p, o);
    };
    return *this;
  }

  /// The rows of `part`'s table, for the member `f` of type P.
  template <class P, class G>
  ParamTable& include(const ParamTable<P>& part, ParamField<G> f) {
    static_assert(std::is_same_v<Member<G>, P>, "a member of the part's type");
    for (const auto& r : part.rows()) {
      ParamSpec s = r.spec;
      if (!f.path.empty()) s.member = f.path + "." + s.member;
      add(
          std::move(s), [read = r.read, g = f.get](ParamReader& p, O& o) { read(p, g(o)); },
          [value = r.value, g = f.get](const O& o) { return value(g(o)); });
    }
    return *this;
  }

  /// Reads every row into `o`, in order. @throw std::invalid_argument (ParamReader's messages).
  void read(ParamReader& p, O& o) const {
    for (const Row& r : rows_) r.read(p, o);
  }

  const std::vector<Row>& rows() const { return rows_; }
  /// The row of parameter `name`. @throw std::logic_error when there is none.
  const Row& row(const std::string& name) const {
    for (const Row& r : rows_)
      if (r.spec.name == name) return r;
    throw std::logic_error("no parameter '" + name + "' in the table");
  }
  std::vector<ParamSpec> specs() const {
    std::vector<ParamSpec> out;
    for (const Row& r : rows_) out.push_back(r.spec);
    return out;
  }

  /// The defaults: a default-constructed O.
  static const O& defaults() {
    static const O d{};
    return d;
  }

 private:
  template <class G>
  using Member = std::remove_cv_t<std::remove_reference_t<std::invoke_result_t<G, O&>>>;

  template <class G>
  static ParamSpec spec(const std::string& name, const std::string& type, std::string def,
                        const ParamField<G>& f, std::string doc) {
    ParamSpec s;
    s.name = name;
    s.type = type;
    s.def = std::move(def);
    s.doc = std::move(doc);
    s.member = f.path;
    return s;
  }
  static std::string join(const std::vector<std::string>& v) {
    std::string s;
    for (const auto& x : v) s += (s.empty() ? "" : " ") + x;
    return s;
  }
  ParamTable& add(ParamSpec s, std::function<void(ParamReader&, O&)> read,
                  std::function<std::string(const O&)> value) {
    for (const Row& r : rows_)
      if (r.spec.name == s.name) throw std::logic_error("parameter '" + s.name + "' given twice");
    rows_.push_back({std::move(s), std::move(read), std::move(value)});
    return *this;
  }

  std::vector<Row> rows_;
};

}  // namespace fcmnet::bridge
