#include "fcmnet/smac/data.h"

#include <cmath>
#include <fstream>
#include <initializer_list>
#include <sstream>

#include <nlohmann/json.hpp>

namespace fcmnet::smac {

namespace {

using json = nlohmann::ordered_json;  // file order: catalog indices follow units.json

const char* const kAttributeNames[kNumAttributes] = {
    "light", "armored", "massive", "biological", "mechanical", "psionic", "structure", "heroic"};
const char* const kPlaneNames[] = {"ground", "air"};

/// Error reporting for one file: every message is "<file>: <path>: <value>: <allowed>".
class Checker {
 public:
  explicit Checker(std::string origin) : origin_(std::move(origin)) {}

  [[noreturn]] void fail(const std::string& path, const std::string& value,
                         const std::string& allowed) const {
    throw DataError(origin_ + ": " + path + ": " + value + ": " + allowed);
  }
  [[noreturn]] void fail(const std::string& path, const json& value,
                         const std::string& allowed) const {
    fail(path, shown(value), allowed);
  }

  static std::string shown(const json& v) {
    std::string s = v.dump();
    if (s.size() > 80) s = s.substr(0, 77) + "...";
    return s;
  }

  const json& field(const json& obj, const std::string& path, const char* key) const {
    const auto it = obj.find(key);
    if (it == obj.end()) fail(join(path, key), std::string("missing"), "required");
    return *it;
  }

  const json& object(const json& v, const std::string& path) const {
    if (!v.is_object()) fail(path, v, "must be a JSON object");
    return v;
  }
  const json& array(const json& v, const std::string& path) const {
    if (!v.is_array()) fail(path, v, "must be a JSON array");
    return v;
  }

  /// Rejects keys not in `allowed` (typos would otherwise be silently ignored).
  void onlyKeys(const json& obj, const std::string& path,
                std::initializer_list<const char*> allowed) const {
    for (auto it = obj.begin(); it != obj.end(); ++it) {
      bool ok = false;
      for (const char* a : allowed) ok = ok || it.key() == a;
      if (!ok) {
        std::string list;
        for (const char* a : allowed) list += std::string(list.empty() ? "" : ", ") + a;
        fail(join(path, it.key().c_str()), std::string("unknown field"), "allowed: " + list);
      }
    }
  }

  /// A number in the interval; lo_open / hi_open make that end exclusive.
  double number(const json& obj, const std::string& path, const char* key, double lo, bool lo_open,
                double hi, bool hi_open) const {
    const json& v = field(obj, path, key);
    return numberValue(v, join(path, key), lo, lo_open, hi, hi_open);
  }
  double numberValue(const json& v, const std::string& path, double lo, bool lo_open, double hi,
                     bool hi_open) const {
    const std::string allowed = std::string("must be a number in ") + (lo_open ? "(" : "[") +
                                fmt(lo) + ", " + fmt(hi) + (hi_open ? ")" : "]");
    if (!v.is_number()) fail(path, v, allowed);
    const double x = v.get<double>();
    const bool ok =
        std::isfinite(x) && (lo_open ? x > lo : x >= lo) && (hi_open ? x < hi : x <= hi);
    if (!ok) fail(path, v, allowed);
    return x;
  }

  int integer(const json& obj, const std::string& path, const char* key, int lo, int hi) const {
    const json& v = field(obj, path, key);
    return integerValue(v, join(path, key), lo, hi);
  }
  int integerValue(const json& v, const std::string& path, int lo, int hi) const {
    const std::string allowed =
        "must be an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]";
    if (!v.is_number_integer()) fail(path, v, allowed);
    const int64_t x = v.get<int64_t>();
    if (x < lo || x > hi) fail(path, v, allowed);
    return int(x);
  }

  std::string string(const json& obj, const std::string& path, const char* key) const {
    const json& v = field(obj, path, key);
    if (!v.is_string()) fail(join(path, key), v, "must be a string");
    return v.get<std::string>();
  }

  /// A string that must be one of `names[0..n)`; returns its index.
  int choice(const json& v, const std::string& path, const char* const* names, int n) const {
    std::string list;
    for (int i = 0; i < n; ++i) list += std::string(i ? ", " : "") + '"' + names[i] + '"';
    if (v.is_string())
      for (int i = 0; i < n; ++i)
        if (v.get<std::string>() == names[i]) return i;
    fail(path, v, "must be one of " + list);
  }

  static std::string join(const std::string& path, const std::string& key) {
    return path.empty() ? key : path + "." + key;
  }
  static std::string index(const std::string& path, size_t i) {
    return path + "[" + std::to_string(i) + "]";
  }
  static std::string fmt(double v) {
    std::ostringstream os;
    os.precision(17);
    os << v;
    return os.str();
  }

 private:
  std::string origin_;
};

json parseJson(const std::string& text, const std::string& origin) {
  try {
    return json::parse(text);
  } catch (const json::parse_error& e) {
    throw DataError(origin + ": not valid JSON: " + e.what());
  }
}

std::string readFile(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw DataError(path + ": cannot be read (missing file or no permission)");
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

/// A bit set of planes from an array of plane names.
uint32_t planeSet(const Checker& c, const json& v, const std::string& path) {
  c.array(v, path);
  if (v.empty()) c.fail(path, v, "must name at least one plane (\"ground\", \"air\")");
  uint32_t set = 0;
  for (size_t i = 0; i < v.size(); ++i) {
    const int p = c.choice(v[i], Checker::index(path, i), kPlaneNames, 2);
    if ((set >> p) & 1u) c.fail(Checker::index(path, i), v[i], "listed twice");
    set |= 1u << p;
  }
  return set;
}

UnitType parseUnit(const Checker& c, const json& u, const std::string& path,
                   const std::string& name) {
  c.object(u, path);
  c.onlyKeys(u, path,
             {"hp", "shield", "armor", "damage", "attacks", "bonuses", "cooldown_s", "attack_range",
              "minimum_scan_range", "speed", "size", "hp_regen_per_s", "attributes", "plane",
              "valid_targets", "targeter"});
  constexpr double kBig = 1e6;
  UnitType t;
  t.name = name;
  t.hp = c.number(u, path, "hp", 0, true, kBig, false);
  t.shield = c.number(u, path, "shield", 0, false, kBig, false);
  t.armor = c.number(u, path, "armor", 0, false, kBig, false);
  t.damage = c.number(u, path, "damage", 0, false, kBig, false);
  t.attacks = c.integer(u, path, "attacks", 1, 100);
  t.cooldown_s = c.number(u, path, "cooldown_s", 0, true, 1000, false);
  t.attack_range = c.number(u, path, "attack_range", 0, false, 1000, false);
  t.minimum_scan_range = c.number(u, path, "minimum_scan_range", 0, false, 1000, false);
  t.speed = c.number(u, path, "speed", 0, false, 1000, false);
  t.size = c.number(u, path, "size", 0, true, 100, false);
  t.hp_regen_per_s = c.number(u, path, "hp_regen_per_s", 0, false, 1000, false);

  const std::string attr_path = Checker::join(path, "attributes");
  const json& attrs = c.array(c.field(u, path, "attributes"), attr_path);
  for (size_t i = 0; i < attrs.size(); ++i) {
    const int a = c.choice(attrs[i], Checker::index(attr_path, i), kAttributeNames, kNumAttributes);
    if ((t.attributes >> a) & 1u) c.fail(Checker::index(attr_path, i), attrs[i], "listed twice");
    t.attributes |= 1u << a;
  }
  const std::string bonus_path = Checker::join(path, "bonuses");
  const json& bonuses = c.object(c.field(u, path, "bonuses"), bonus_path);
  for (auto it = bonuses.begin(); it != bonuses.end(); ++it) {
    const std::string p = Checker::join(bonus_path, it.key());
    const int a = c.choice(json(it.key()), p + " (attribute)", kAttributeNames, kNumAttributes);
    t.bonus[a] = c.numberValue(it.value(), p, 0, false, kBig, false);
  }
  t.plane =
      Plane(c.choice(c.field(u, path, "plane"), Checker::join(path, "plane"), kPlaneNames, 2));
  t.valid_targets =
      planeSet(c, c.field(u, path, "valid_targets"), Checker::join(path, "valid_targets"));

  const std::string tp = Checker::join(path, "targeter");
  const json& targeter = c.object(c.field(u, path, "targeter"), tp);
  static const char* const kTargeters[] = {"standard", "laser_beam"};
  t.targeter =
      Targeter(c.choice(c.field(targeter, tp, "type"), Checker::join(tp, "type"), kTargeters, 2));
  if (t.targeter == Targeter::kLaserBeam) {
    c.onlyKeys(targeter, tp, {"type", "width", "height"});
    t.beam_width = c.number(targeter, tp, "width", 0, true, 100, false);
    t.beam_height = c.number(targeter, tp, "height", 0, true, 100, false);
  } else {
    c.onlyKeys(targeter, tp, {"type"});
  }
  return t;
}

bool validName(const std::string& s) {
  if (s.empty() || s.size() > 64) return false;
  for (char ch : s)
    if (!((ch >= 'a' && ch <= 'z') || (ch >= '0' && ch <= '9') || ch == '_')) return false;
  return true;
}

}  // namespace

const char* attributeName(Attribute a) {
  return kAttributeNames[static_cast<int>(a)];
}

double UnitType::hitDamage(const UnitType& target) const {
  double d = damage;
  for (int a = 0; a < kNumAttributes; ++a)
    if ((target.attributes >> a) & 1u) d += bonus[a];
  return d;
}

int UnitCatalog::find(const std::string& name) const {
  for (size_t i = 0; i < types.size(); ++i)
    if (types[i].name == name) return int(i);
  return -1;
}

UnitCatalog parseUnits(const std::string& json_text, const std::string& origin) {
  const Checker c(origin);
  const json root = parseJson(json_text, origin);
  c.object(root, "(top level)");
  c.onlyKeys(root, "", {"source", "shields", "units"});
  c.field(root, "", "source");
  UnitCatalog cat;
  const json& shields = c.object(c.field(root, "", "shields"), "shields");
  c.onlyKeys(shields, "shields", {"regen_delay_s", "regen_per_s"});
  cat.shield_regen_delay_s = c.number(shields, "shields", "regen_delay_s", 0, false, 1e6, false);
  cat.shield_regen_per_s = c.number(shields, "shields", "regen_per_s", 0, false, 1e6, false);
  const json& units = c.object(c.field(root, "", "units"), "units");
  if (units.empty()) c.fail("units", units, "must define at least one unit type");
  for (auto it = units.begin(); it != units.end(); ++it) {
    const std::string path = "units." + it.key();
    if (!validName(it.key()))
      c.fail(path, json(it.key()), "a unit name must be 1-64 characters of a-z, 0-9, _");
    cat.types.push_back(parseUnit(c, it.value(), path, it.key()));
  }
  return cat;
}

UnitCatalog loadUnits(const std::string& path) {
  return parseUnits(readFile(path), path);
}

MapSpec parseMap(const std::string& json_text, const UnitCatalog& units,
                 const std::string& origin) {
  const Checker c(origin);
  const json root = parseJson(json_text, origin);
  c.object(root, "(top level)");
  c.onlyKeys(root, "",
             {"name", "source", "width", "height", "episode_limit", "unit_type_bits",
              "unit_type_ids", "attack_point", "groups", "terrain"});
  c.field(root, "", "source");
  MapSpec m;
  m.name = c.string(root, "", "name");
  if (!validName(m.name))
    c.fail("name", json(m.name), "a map name must be 1-64 characters of a-z, 0-9, _");
  m.width = c.integer(root, "", "width", 1, 1024);
  m.height = c.integer(root, "", "height", 1, 1024);
  m.episode_limit = c.integer(root, "", "episode_limit", 1, 1000000);
  m.unit_type_bits = c.integer(root, "", "unit_type_bits", 0, 32);

  // Terrain: `height` rows of `width` cells, the first row the northernmost (y = height - 1).
  const json& terrain = c.array(c.field(root, "", "terrain"), "terrain");
  if (int(terrain.size()) != m.height)
    c.fail("terrain", std::to_string(terrain.size()) + " rows",
           "must have `height` = " + std::to_string(m.height) + " rows");
  m.walkable.assign(size_t(m.width) * m.height, 0);
  for (int r = 0; r < m.height; ++r) {
    const std::string rp = Checker::index("terrain", size_t(r));
    const json& row = terrain[size_t(r)];
    if (!row.is_string()) c.fail(rp, row, "must be a string");
    const std::string s = row.get<std::string>();
    if (int(s.size()) != m.width)
      c.fail(rp, row, "must have `width` = " + std::to_string(m.width) + " characters");
    const int y = m.height - 1 - r;
    for (int x = 0; x < m.width; ++x) {
      const char ch = s[size_t(x)];
      if (ch != '_' && ch != 'X' && ch != 'C')
        c.fail(rp, row,
               "column " + std::to_string(x) + " is '" + std::string(1, ch) +
                   "': cells must be '_' (walkable), 'X' or 'C' (blocked)");
      m.walkable[size_t(y) * m.width + x] = ch == '_';
    }
  }

  const json& ap = c.array(c.field(root, "", "attack_point"), "attack_point");
  if (ap.size() != 2) c.fail("attack_point", ap, "must be [x, y]");
  m.attack_x = c.numberValue(ap[0], "attack_point[0]", 0, false, m.width, false);
  m.attack_y = c.numberValue(ap[1], "attack_point[1]", 0, false, m.height, false);

  const json& groups = c.array(c.field(root, "", "groups"), "groups");
  if (groups.empty()) c.fail("groups", groups, "must list at least one ally and one enemy group");
  bool seen_enemy_group = false;
  for (size_t gi = 0; gi < groups.size(); ++gi) {
    const std::string gp = Checker::index("groups", gi);
    const json& g = c.object(groups[gi], gp);
    c.onlyKeys(g, gp, {"faction", "x", "y", "units"});
    GroupSpec spec;
    static const char* const kFactions[] = {"ally", "enemy"};
    spec.ally =
        c.choice(c.field(g, gp, "faction"), Checker::join(gp, "faction"), kFactions, 2) == 0;
    if (spec.ally && seen_enemy_group)
      c.fail(Checker::join(gp, "faction"), json("ally"),
             "ally groups must come before the enemy groups (allies are units 0..n_agents-1)");
    seen_enemy_group = seen_enemy_group || !spec.ally;
    spec.x = c.number(g, gp, "x", 0, false, m.width, false);
    spec.y = c.number(g, gp, "y", 0, false, m.height, false);
    const std::string up = Checker::join(gp, "units");
    const json& list = c.array(c.field(g, gp, "units"), up);
    if (list.empty()) c.fail(up, list, "must list at least one unit type");
    for (size_t k = 0; k < list.size(); ++k) {
      const std::string kp = Checker::index(up, k);
      const json& e = c.object(list[k], kp);
      c.onlyKeys(e, kp, {"type", "count"});
      const std::string type = c.string(e, kp, "type");
      const int ti = units.find(type);
      if (ti < 0) {
        std::string known;
        for (const auto& t : units.types) known += std::string(known.empty() ? "" : ", ") + t.name;
        c.fail(Checker::join(kp, "type"), json(type), "unknown unit type (known: " + known + ")");
      }
      const int count = c.integer(e, kp, "count", 1, 1000);
      spec.units.emplace_back(ti, count);
      (spec.ally ? m.num_agents : m.num_enemies) += count;
      const bool shields = units.types[size_t(ti)].shield > 0;
      (spec.ally ? m.ally_has_shields : m.enemy_has_shields) |= shields;
    }
    m.groups.push_back(std::move(spec));
  }
  if (m.num_agents == 0) c.fail("groups", std::string("no ally group"), "needs at least one ally");
  if (m.num_enemies == 0)
    c.fail("groups", std::string("no enemy group"), "needs at least one enemy");
  if (m.num_agents + m.num_enemies > 4096)
    c.fail("groups", std::to_string(m.num_agents + m.num_enemies) + " units", "at most 4096");

  // The one-hot unit type: SMAC's unit_type_bits, and which bit each type of the map sets.
  m.type_bit.assign(units.types.size(), -1);
  const auto ids = root.find("unit_type_ids");
  if (m.unit_type_bits == 0) {
    if (ids != root.end()) c.fail("unit_type_ids", *ids, "only allowed when unit_type_bits > 0");
  } else {
    if (ids == root.end())
      c.fail("unit_type_ids", std::string("missing"),
             "required when unit_type_bits > 0: {\"<unit type>\": bit, ...}");
    c.object(*ids, "unit_type_ids");
    for (auto it = ids->begin(); it != ids->end(); ++it) {
      const std::string p = Checker::join("unit_type_ids", it.key());
      const int ti = units.find(it.key());
      if (ti < 0) c.fail(p, json(it.key()), "unknown unit type");
      m.type_bit[size_t(ti)] = c.integerValue(it.value(), p, 0, m.unit_type_bits - 1);
    }
    for (const auto& g : m.groups)
      for (const auto& [ti, count] : g.units)
        if (m.type_bit[size_t(ti)] < 0)
          c.fail("unit_type_ids", json(units.types[size_t(ti)].name),
                 "every unit type of the map needs a bit when unit_type_bits > 0");
  }
  return m;
}

MapSpec loadMap(const std::string& path, const UnitCatalog& units) {
  return parseMap(readFile(path), units, path);
}

std::string mapPath(const std::string& config_dir, const std::string& name) {
  return config_dir + "/maps/" + name + ".json";
}

const std::vector<std::string>& paperMaps() {
  static const std::vector<std::string> maps = {"2m_vs_1z", "3m",         "2c_vs_64zg", "3s_vs_3z",
                                                "3s_vs_4z", "10m_vs_11m", "5m_vs_6m"};
  return maps;
}

}  // namespace fcmnet::smac
