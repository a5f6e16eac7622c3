// The micromanagement engine's data (docs/smac.md): the shipped units and seven maps load with
// SMAClite's and SMAC's figures, and every kind of malformed file fails with a message naming the
// file, the field, the value and what is allowed.
#include <gtest/gtest.h>

#include <algorithm>
#include <fstream>
#include <functional>
#include <sstream>
#include <string>

#include <nlohmann/json.hpp>

#include "fcmnet/smac/orca.h"
#include "smac_test_util.h"

namespace fcmnet::smac {
namespace {

using nlohmann::json;
using test::kConfigDir;
using test::shippedUnits;

std::string readText(const std::string& path) {
  std::ifstream in(path);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

const std::string kUnitsPath = std::string(kConfigDir) + "/units.json";

// Spot checks against SMAClite's smaclite_units/*.json.
TEST(SmacData, UnitsHaveSmacliteFigures) {
  const UnitCatalog c = shippedUnits();
  ASSERT_EQ(c.types.size(), 5u);
  EXPECT_DOUBLE_EQ(c.shield_regen_delay_s, 10);
  EXPECT_DOUBLE_EQ(c.shield_regen_per_s, 2);
  const UnitType& m = c.types[size_t(c.find("marine"))];
  EXPECT_DOUBLE_EQ(m.hp, 45);
  EXPECT_DOUBLE_EQ(m.damage, 6);
  EXPECT_DOUBLE_EQ(m.cooldown_s, 0.61);
  EXPECT_DOUBLE_EQ(m.attack_range, 5);
  EXPECT_DOUBLE_EQ(m.radius(), 0.375);
  EXPECT_TRUE(m.has(Attribute::kLight) && m.has(Attribute::kBiological));
  EXPECT_TRUE(m.canTarget(Plane::kAir));
  const UnitType& z = c.types[size_t(c.find("zealot"))];
  EXPECT_DOUBLE_EQ(z.shield, 50);
  EXPECT_EQ(z.attacks, 2);
  EXPECT_DOUBLE_EQ(z.attack_range, 0.1);  // MELEE_ATTACK_RANGE
  EXPECT_FALSE(z.canTarget(Plane::kAir));
  const UnitType& col = c.types[size_t(c.find("colossus"))];
  EXPECT_EQ(col.targeter, Targeter::kLaserBeam);
  EXPECT_DOUBLE_EQ(col.beam_width, 2.8);
  EXPECT_DOUBLE_EQ(col.beam_height, 0.3);
  EXPECT_DOUBLE_EQ(col.bonus[int(Attribute::kLight)], 5);
  EXPECT_DOUBLE_EQ(c.types[size_t(c.find("zergling"))].hp_regen_per_s, 0.38);
  EXPECT_DOUBLE_EQ(c.types[size_t(c.find("stalker"))].speed, 4.13);
  EXPECT_EQ(c.find("hydralisk"), -1);
}

// Compositions and limits as SMAC's smac_maps.py; SMAClite's group centres.
TEST(SmacData, SevenMapsLoadWithSmacCompositions) {
  const UnitCatalog c = shippedUnits();
  struct Expect {
    const char* name;
    int agents, enemies, limit;
    bool ally_shields, enemy_shields;
  };
  const Expect expect[] = {
      {"2m_vs_1z", 2, 1, 150, false, true},    {"3m", 3, 3, 60, false, false},
      {"2c_vs_64zg", 2, 64, 400, true, false}, {"3s_vs_3z", 3, 3, 150, true, true},
      {"3s_vs_4z", 3, 4, 200, true, true},     {"10m_vs_11m", 10, 11, 150, false, false},
      {"5m_vs_6m", 5, 6, 70, false, false},
  };
  ASSERT_EQ(paperMaps().size(), 7u);
  for (const Expect& e : expect) {
    SCOPED_TRACE(e.name);
    const MapSpec m = test::shippedMap(e.name, c);
    EXPECT_EQ(m.name, e.name);
    EXPECT_EQ(m.num_agents, e.agents);
    EXPECT_EQ(m.num_enemies, e.enemies);
    EXPECT_EQ(m.episode_limit, e.limit);
    EXPECT_EQ(m.ally_has_shields, e.ally_shields);
    EXPECT_EQ(m.enemy_has_shields, e.enemy_shields);
    EXPECT_EQ(m.unit_type_bits, 0);
    EXPECT_EQ(m.width, 32);
    EXPECT_EQ(m.height, 32);
    EXPECT_NE(std::find(paperMaps().begin(), paperMaps().end(), e.name), paperMaps().end());
  }
  const MapSpec zg = test::shippedMap("2c_vs_64zg", c);
  // The colossi on the west, the zerglings in four groups of 16 over the east, attacking west.
  ASSERT_EQ(zg.groups.size(), 5u);
  EXPECT_DOUBLE_EQ(zg.groups[0].x, 8);
  EXPECT_DOUBLE_EQ(zg.groups[1].x, 22);
  EXPECT_DOUBLE_EQ(zg.groups[1].y, 8);
  EXPECT_DOUBLE_EQ(zg.groups[4].y, 24);
  EXPECT_DOUBLE_EQ(zg.attack_x, 8);
  // all_green.slt: open between the walls, no ravine wall at y = 12.
  EXPECT_TRUE(zg.isWalkable(16, 12));
  EXPECT_TRUE(zg.isWalkable(16, 16));
  EXPECT_FALSE(zg.isWalkable(1, 16));
  EXPECT_FALSE(zg.isWalkable(16, 1));
}

// The terrain's rectangles (SMAClite StaticObstacle.from_terrain) cover exactly the blocked cells.
// simple.slt: y 0..7 and 24..31 blocked, full width.
TEST(SmacData, TerrainRectanglesCoverTheBlockedCells) {
  const UnitCatalog c = shippedUnits();
  const MapSpec simple = test::shippedMap("3m", c);
  const std::vector<Rect> r = terrainRectangles(simple);
  ASSERT_EQ(r.size(), 2u);
  EXPECT_EQ(r[0].x, 0);
  EXPECT_EQ(r[0].y, 0);
  EXPECT_EQ(r[0].w, 32);
  EXPECT_EQ(r[0].h, 8);
  EXPECT_EQ(r[1].y, 24);
  EXPECT_EQ(r[1].h, 8);
  for (const std::string& name : paperMaps()) {
    SCOPED_TRACE(name);
    const MapSpec m = test::shippedMap(name, c);
    std::vector<int> cover(size_t(m.width) * m.height, 0);
    for (const Rect& q : terrainRectangles(m))
      for (int y = q.y; y < q.y + q.h; ++y)
        for (int x = q.x; x < q.x + q.w; ++x) {
          EXPECT_FALSE(m.isWalkable(x, y)) << x << "," << y;
          cover[size_t(y) * m.width + x] = 1;
        }
    for (int y = 0; y < m.height; ++y)
      for (int x = 0; x < m.width; ++x)
        EXPECT_EQ(cover[size_t(y) * m.width + x], m.isWalkable(x, y) ? 0 : 1) << x << "," << y;
  }
}

// --- Malformed files -------------------------------------------------------------------------

/// parseUnits of units.json after `edit`; returns the error message ("" if none).
std::string unitsError(const std::function<void(json&)>& edit) {
  json j = json::parse(readText(kUnitsPath));
  edit(j);
  try {
    parseUnits(j.dump(), "bad_units.json");
  } catch (const DataError& e) {
    return e.what();
  }
  return "";
}

std::string mapError(const std::function<void(json&)>& edit) {
  json j = json::parse(readText(mapPath(kConfigDir, "3m")));
  edit(j);
  try {
    parseMap(j.dump(), shippedUnits(), "bad_map.json");
  } catch (const DataError& e) {
    return e.what();
  }
  return "";
}

TEST(SmacData, MalformedUnitsFileErrorsNameFileFieldValueAndAllowed) {
  EXPECT_EQ(unitsError([](json&) {}), "");
  EXPECT_EQ(unitsError([](json& j) { j["units"]["marine"]["cooldown_s"] = -1; }),
            "bad_units.json: units.marine.cooldown_s: -1: must be a number in (0, 1000]");
  EXPECT_EQ(unitsError([](json& j) { j["units"]["zealot"].erase("hp"); }),
            "bad_units.json: units.zealot.hp: missing: required");
  EXPECT_EQ(unitsError([](json& j) { j["units"]["marine"]["hp"] = "45"; }),
            "bad_units.json: units.marine.hp: \"45\": must be a number in (0, 1000000]");
  EXPECT_EQ(unitsError([](json& j) { j["units"]["marine"]["attacks"] = 1.5; }),
            "bad_units.json: units.marine.attacks: 1.5: must be an integer in [1, 100]");
  EXPECT_EQ(unitsError([](json& j) { j["units"]["marine"]["attributes"][1] = "shiny"; }),
            "bad_units.json: units.marine.attributes[1]: \"shiny\": must be one of \"light\", "
            "\"armored\", \"massive\", \"biological\", \"mechanical\", \"psionic\", "
            "\"structure\", \"heroic\"");
  EXPECT_EQ(unitsError([](json& j) { j["units"]["stalker"]["bonuses"]["armoured"] = 5; }),
            "bad_units.json: units.stalker.bonuses.armoured (attribute): \"armoured\": must be one "
            "of \"light\", \"armored\", \"massive\", \"biological\", \"mechanical\", \"psionic\", "
            "\"structure\", \"heroic\"");
  EXPECT_EQ(unitsError([](json& j) { j["units"]["marine"]["hitpoints"] = 45; }),
            "bad_units.json: units.marine.hitpoints: unknown field: allowed: hp, shield, armor, "
            "damage, attacks, bonuses, cooldown_s, attack_range, minimum_scan_range, speed, size, "
            "hp_regen_per_s, attributes, plane, valid_targets, targeter");
  EXPECT_EQ(unitsError([](json& j) { j["units"]["colossus"]["targeter"].erase("width"); }),
            "bad_units.json: units.colossus.targeter.width: missing: required");
  EXPECT_EQ(unitsError([](json& j) { j["units"]["marine"]["valid_targets"] = json::array(); }),
            "bad_units.json: units.marine.valid_targets: []: must name at least one plane "
            "(\"ground\", \"air\")");
  EXPECT_EQ(unitsError([](json& j) { j.erase("source"); }),
            "bad_units.json: source: missing: required");
  EXPECT_EQ(unitsError([](json& j) { j["units"]["Marine!"] = j["units"]["marine"]; }),
            "bad_units.json: units.Marine!: \"Marine!\": a unit name must be 1-64 characters of "
            "a-z, 0-9, _");
  // Not JSON at all, and a missing file.
  try {
    parseUnits("{\"units\": [", "broken.json");
    FAIL();
  } catch (const DataError& e) {
    EXPECT_EQ(std::string(e.what()).rfind("broken.json: not valid JSON: ", 0), 0u) << e.what();
  }
  try {
    loadUnits("config/smac/no_such_file.json");
    FAIL();
  } catch (const DataError& e) {
    EXPECT_EQ(std::string(e.what()),
              "config/smac/no_such_file.json: cannot be read (missing file or no permission)");
  }
}

TEST(SmacData, MalformedMapFileErrorsNameFileFieldValueAndAllowed) {
  EXPECT_EQ(mapError([](json&) {}), "");
  EXPECT_EQ(mapError([](json& j) { j["episode_limit"] = 0; }),
            "bad_map.json: episode_limit: 0: must be an integer in [1, 1000000]");
  EXPECT_EQ(mapError([](json& j) { j["groups"][1]["units"][0]["type"] = "hydralisk"; }),
            "bad_map.json: groups[1].units[0].type: \"hydralisk\": unknown unit type (known: "
            "marine, stalker, zealot, colossus, zergling)");
  EXPECT_EQ(mapError([](json& j) { j["groups"][0]["units"][0]["count"] = 0; }),
            "bad_map.json: groups[0].units[0].count: 0: must be an integer in [1, 1000]");
  EXPECT_EQ(mapError([](json& j) { j["groups"][0]["faction"] = "friend"; }),
            "bad_map.json: groups[0].faction: \"friend\": must be one of \"ally\", \"enemy\"");
  EXPECT_EQ(mapError([](json& j) { j["groups"][1]["x"] = 40; }),
            "bad_map.json: groups[1].x: 40: must be a number in [0, 32]");
  EXPECT_EQ(mapError([](json& j) { std::swap(j["groups"][0], j["groups"][1]); }),
            "bad_map.json: groups[1].faction: \"ally\": ally groups must come before the enemy "
            "groups (allies are units 0..n_agents-1)");
  EXPECT_EQ(mapError([](json& j) { j["terrain"][3] = "___"; }),
            "bad_map.json: terrain[3]: \"___\": must have `width` = 32 characters");
  EXPECT_EQ(mapError([](json& j) { j["terrain"][9] = std::string(31, '_') + "#"; }),
            "bad_map.json: terrain[9]: \"" + std::string(31, '_') +
                "#\": column 31 is '#': cells must be '_' (walkable), 'X' or 'C' (blocked)");
  EXPECT_EQ(mapError([](json& j) { j["terrain"].erase(0); }),
            "bad_map.json: terrain: 31 rows: must have `height` = 32 rows");
  EXPECT_EQ(mapError([](json& j) { j["attack_point"] = json::array({9}); }),
            "bad_map.json: attack_point: [9]: must be [x, y]");
  EXPECT_EQ(mapError([](json& j) { j["unit_type_bits"] = 2; }),
            "bad_map.json: unit_type_ids: missing: required when unit_type_bits > 0: "
            "{\"<unit type>\": bit, ...}");
  EXPECT_EQ(mapError([](json& j) {
              j["unit_type_bits"] = 2;
              j["unit_type_ids"] = {{"marine", 2}};
            }),
            "bad_map.json: unit_type_ids.marine: 2: must be an integer in [0, 1]");
  EXPECT_EQ(mapError([](json& j) { j["groups"].erase(1); }),
            "bad_map.json: groups: no enemy group: needs at least one enemy");
  EXPECT_EQ(mapError([](json& j) { j["limit"] = 60; }),
            "bad_map.json: limit: unknown field: allowed: name, source, width, height, "
            "episode_limit, unit_type_bits, unit_type_ids, attack_point, groups, terrain");
}

// A map with unit types in its observations (SMAC's unit_type_bits > 0, as 2s3z: stalkers and
// zealots, bits 2) parses its bits.
TEST(SmacData, UnitTypeBits) {
  const UnitCatalog c = shippedUnits();
  json j = json::parse(readText(mapPath(kConfigDir, "3s_vs_3z")));
  j["unit_type_bits"] = 2;
  j["unit_type_ids"] = {{"stalker", 0}, {"zealot", 1}};
  const MapSpec m = parseMap(j.dump(), c, "typed.json");
  EXPECT_EQ(m.type_bit[size_t(c.find("stalker"))], 0);
  EXPECT_EQ(m.type_bit[size_t(c.find("zealot"))], 1);
  EXPECT_EQ(m.type_bit[size_t(c.find("marine"))], -1);
}

}  // namespace
}  // namespace fcmnet::smac
