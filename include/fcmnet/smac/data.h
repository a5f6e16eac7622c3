#pragma once
/// @file data.h
/// The facts of the StarCraft-style micromanagement engine (docs/smac.md), read from JSON:
/// unit types (config/smac/units.json) and maps (config/smac/maps/<map>.json). ROS-free.
///
/// Every fact is data and every file says where its facts come from (its "source" field): unit
/// statistics from SMAClite (`uoe-agents/smaclite`, smaclite/env/units/smaclite_units/*.json),
/// map compositions and episode limits from SMAC (`oxwhirl/smac`, smac_maps.py), layouts and
/// terrain from SMAClite's maps. The loaders check every field and throw DataError with a message
/// "<file>: <field>: <value>: <what is allowed>".

#include <array>
#include <cstdint>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

namespace fcmnet::smac {

/// A bad data file: the message names the file, the field (a JSON path such as
/// `units.marine.cooldown_s`), the value and what is allowed.
class DataError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Unit attributes that damage bonuses refer to (SMAClite unit_type.py: Attribute).
enum class Attribute : uint8_t {
  kLight,
  kArmored,
  kMassive,
  kBiological,
  kMechanical,
  kPsionic,
  kStructure,
  kHeroic,
};
constexpr int kNumAttributes = 8;
/// The data files' names of the attributes, in enum order ("light", "armored", ...).
const char* attributeName(Attribute a);

/// Where a unit moves (SMAClite plane.py). Collision avoidance works within a plane; terrain
/// blocks ground units only.
enum class Plane : uint8_t { kGround, kAir };

/// How an attack lands (SMAClite targeters/targeter.py).
enum class Targeter : uint8_t {
  kStandard,   ///< the target alone
  kLaserBeam,  ///< every opposing unit touching a beam_width x beam_height rectangle at the target
};

/// One unit type: SMAClite's UnitStats, in world units (1 = one terrain cell) and seconds.
struct UnitType {
  std::string name;
  double hp = 0;      ///< maximal hit points, > 0
  double shield = 0;  ///< maximal shield, >= 0 (0: no shield)
  double armor = 0;   ///< subtracted from each hit's damage after the shield absorbed its part
  double damage = 0;  ///< per hit
  int attacks = 1;    ///< hits per attack (zealot, colossus: 2)
  /// Added to `damage` against a target with the attribute (stalker: +5 vs armored).
  std::array<double, kNumAttributes> bonus{};
  double cooldown_s = 0;    ///< seconds between attacks, > 0
  double attack_range = 0;  ///< edge-to-edge reach of an attack
  double minimum_scan_range =
      0;                      ///< how far an attack-moving unit picks up targets (edge of target)
  double speed = 0;           ///< maximal speed [units/s], >= 0
  double size = 0;            ///< diameter; radius() = size / 2
  double hp_regen_per_s = 0;  ///< hit points regenerated per second (zergling: 0.38)
  uint32_t attributes = 0;    ///< bit a: has Attribute a
  Plane plane = Plane::kGround;
  uint32_t valid_targets = 0;  ///< bit p: can attack units on Plane p
  Targeter targeter = Targeter::kStandard;
  double beam_width = 0, beam_height = 0;  ///< kLaserBeam: the rectangle (across x along the shot)

  double radius() const { return 0.5 * size; }
  bool has(Attribute a) const { return (attributes >> static_cast<int>(a)) & 1u; }
  bool canTarget(Plane p) const { return (valid_targets >> static_cast<int>(p)) & 1u; }
  /// Damage of one hit on `target` before shields and armour: damage + the bonuses for the
  /// target's attributes (SMAClite unit.py: Unit.deal_damage).
  double hitDamage(const UnitType& target) const;
};

/// The unit types of units.json, and the shield rules that apply to every unit with a shield.
struct UnitCatalog {
  double shield_regen_delay_s = 10;  ///< seconds without a hit before the shield regenerates
  double shield_regen_per_s = 2;     ///< shield regenerated per second after that
  std::vector<UnitType> types;
  /// Index of the type called `name`, or -1.
  int find(const std::string& name) const;
};

/// One group of units placed around a centre (SMAClite map.py: Group).
struct GroupSpec {
  bool ally = true;
  double x = 0, y = 0;                     ///< the group's centre
  std::vector<std::pair<int, int>> units;  ///< (type index in the catalog, count), in file order
};

/// One map: its size and terrain, its groups, the enemies' attack point and SMAC's episode limit.
struct MapSpec {
  std::string name;
  int width = 0, height = 0;
  /// walkable[y * width + x]: cell [x, x+1) x [y, y+1) is walkable ('_' in the file).
  std::vector<uint8_t> walkable;
  std::vector<GroupSpec> groups;  ///< in file order; ally groups are placed first (docs/smac.md)
  double attack_x = 0, attack_y = 0;  ///< where the enemies attack-move to
  int episode_limit = 0;              ///< agent steps (SMAC map_param_registry[...]["limit"])
  /// SMAC's unit_type_bits: the one-hot unit type's size in observations and state (0 when
  /// SMAC has none, as on all seven maps of the FCMNet paper).
  int unit_type_bits = 0;
  /// By catalog type index: its bit in the one-hot unit type, or -1 (only with unit_type_bits).
  std::vector<int> type_bit;
  // Derived:
  int num_agents = 0, num_enemies = 0;
  bool ally_has_shields = false, enemy_has_shields = false;  ///< a unit of that side has shields

  bool isWalkable(int x, int y) const {
    return x >= 0 && y >= 0 && x < width && y < height && walkable[size_t(y) * width + x];
  }
};

/// Parses units.json text; `origin` names the file in error messages. @throw DataError
UnitCatalog parseUnits(const std::string& json_text, const std::string& origin);
/// Reads and parses a units file. @throw DataError (also for a file that cannot be read)
UnitCatalog loadUnits(const std::string& path);
/// Parses a map file's text against `units` (its unit types must be in the catalog).
/// @throw DataError
MapSpec parseMap(const std::string& json_text, const UnitCatalog& units, const std::string& origin);
/// Reads and parses a map file. @throw DataError
MapSpec loadMap(const std::string& path, const UnitCatalog& units);
/// `<config_dir>/maps/<name>.json` (config_dir: e.g. "config/smac").
std::string mapPath(const std::string& config_dir, const std::string& name);

/// The seven SMAC maps of the FCMNet paper: 2m_vs_1z, 3m, 2c_vs_64zg, 3s_vs_3z, 3s_vs_4z,
/// 10m_vs_11m, 5m_vs_6m.
const std::vector<std::string>& paperMaps();

}  // namespace fcmnet::smac
