#include "fcmnet/core/settings_pin.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <sstream>

namespace fcmnet {

namespace {

constexpr const char* kFormat = "fcmnet/settings/1";

std::string quoted(const std::string& s) {
  return "'" + s + "'";
}

/// -1: a weaker than b, 0: equal, 1: a stronger than b, 2: different but neither (sideways).
int strength(SettingStrength k, const std::string& a, const std::string& b) {
  if (a == b) return 0;
  switch (k) {
    case SettingStrength::kTrueIsStronger:
      return a == "true" && b == "false" ? 1 : a == "false" && b == "true" ? -1 : 2;
    case SettingStrength::kFalseIsStronger:
      return a == "false" && b == "true" ? 1 : a == "true" && b == "false" ? -1 : 2;
    case SettingStrength::kSetIsStronger:
      return b.empty() ? 1 : a.empty() ? -1 : 2;
    case SettingStrength::kUnsetIsStronger:
      return a.empty() ? 1 : b.empty() ? -1 : 2;
  }
  return 2;
}

/// The record's settings by name; false when there is no file. @throw SettingsPinError.
bool readRecord(const std::string& path, std::map<std::string, std::string>* out) {
  struct stat st {};
  if (::lstat(path.c_str(), &st) != 0) {
    if (errno == ENOENT) return false;
    throw SettingsPinError("settings record '" + path + "': " + std::strerror(errno));
  }
  if (!S_ISREG(st.st_mode))
    throw SettingsPinError("settings record '" + path +
                           "' is not a regular file (a symbolic link or other): refusing it");
  if (st.st_mode & (S_IWGRP | S_IWOTH))
    throw SettingsPinError("settings record '" + path +
                           "' may be written by its group or others: refusing it (chmod 600)");
  std::ifstream in(path);
  std::stringstream text;
  text << in.rdbuf();
  if (!in.good() && !in.eof())
    throw SettingsPinError("settings record '" + path + "' cannot be read");
  try {
    const nlohmann::json j = nlohmann::json::parse(text.str());
    if (!j.is_object() || j.value("format", "") != kFormat || !j.contains("settings") ||
        !j["settings"].is_object())
      throw SettingsPinError("settings record '" + path + "' is not a " + kFormat + " record");
    for (const auto& [name, value] : j["settings"].items()) {
      if (!value.is_string())
        throw SettingsPinError("settings record '" + path + "': setting '" + name +
                               "' is not a string");
      (*out)[name] = value.get<std::string>();
    }
  } catch (const nlohmann::json::exception& e) {
    throw SettingsPinError("settings record '" + path + "' does not parse: " + e.what());
  }
  return true;
}

void writeRecord(const std::string& path, const std::string& who,
                 const std::map<std::string, std::string>& settings) {
  nlohmann::json j;
  j["format"] = kFormat;
  j["node"] = who;
  j["settings"] = nlohmann::json::object();
  for (const auto& [name, value] : settings) j["settings"][name] = value;
  const std::string text = j.dump(2) + "\n";
  const std::filesystem::path p(path);
  std::error_code ec;
  if (p.has_parent_path()) std::filesystem::create_directories(p.parent_path(), ec);
  const std::string tmp = path + ".tmp." + std::to_string(::getpid());
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_NOFOLLOW, 0600);
  if (fd < 0)
    throw SettingsPinError("settings record '" + path + "': cannot write '" + tmp +
                           "': " + std::strerror(errno));
  const bool ok = ::write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size()) &&
                  ::fsync(fd) == 0;
  ::close(fd);
  if (!ok || ::rename(tmp.c_str(), path.c_str()) != 0) {
    const std::string why = std::strerror(errno);
    ::unlink(tmp.c_str());
    throw SettingsPinError("settings record '" + path + "': cannot write it: " + why);
  }
}

}  // namespace

std::vector<SettingChange> compareSettings(const std::vector<PinnedSetting>& recorded,
                                           const std::vector<PinnedSetting>& now) {
  std::vector<SettingChange> out;
  for (const PinnedSetting& n : now)
    for (const PinnedSetting& r : recorded) {
      if (r.name != n.name) continue;
      const int s = strength(n.strength, n.value, r.value);
      if (s != 0) out.push_back({n.name, r.value, n.value, s != 1, s == 1});
    }
  return out;
}

PinOutcome pinSettings(const std::string& path, const std::string& who,
                       const std::vector<PinnedSetting>& now, bool accept_changes,
                       const std::string& override_hint) {
  std::map<std::string, std::string> rec;
  PinOutcome out;
  out.first = !readRecord(path, &rec);
  std::vector<PinnedSetting> recorded;
  for (const PinnedSetting& n : now)
    if (rec.count(n.name)) recorded.push_back({n.name, rec[n.name], n.strength});
  out.changes = compareSettings(recorded, now);
  std::string refused;
  for (const SettingChange& c : out.changes)
    if (c.weaker)
      refused += "\n  ~" + c.name + ": " + quoted(c.recorded) + " when first started, " +
                 quoted(c.now) + " now";
  if (!refused.empty() && !accept_changes)
    throw SettingsPinError(
        who + ": SECURITY SETTINGS CHANGED since this node first started in this run (record '" +
        path + "'); refusing to start with:" + refused +
        "\nA changed value on the parameter server is not trusted across a restart "
        "(docs/security.md, \"Settings that fail closed\"). If the change is yours, restart with " +
        override_hint + ".");
  bool changed = out.first;
  for (const PinnedSetting& n : now) {
    auto it = rec.find(n.name);
    if (it == rec.end() || it->second != n.value) changed = true;
    rec[n.name] = n.value;
  }
  if (changed) writeRecord(path, who, rec);
  return out;
}

std::string settingsRecordName(const std::string& node_name, const std::string& suffix) {
  std::string s = node_name;
  while (!s.empty() && s.front() == '/') s.erase(s.begin());
  for (char& c : s) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '_' || c == '.' || c == '-';
    if (!ok) c = '-';
  }
  if (s.empty()) s = "node";
  return s + suffix;
}

}  // namespace fcmnet
