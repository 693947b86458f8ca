// Configuration validation: values in SI, defaults, and file:line:column errors.
// Every YAML text below is written so the line and column of each key and
// value can be read off it (lines and columns are 1-based).
#include <frmdem/config/yaml.hpp>

#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>
#include <numbers>
#include <string>
#include <vector>

namespace cfg = frmdem::config;

namespace {

std::vector<cfg::ParamSpec> material_spec() {
  auto young = cfg::quantity("young", "Pa", std::nullopt, "Young's modulus of the grains");
  young.min = 0.0;
  auto friction = cfg::quantity("friction", "", "0.5", "Coulomb friction coefficient");
  friction.min = 0.0;
  friction.max = 1.0;
  auto seed = cfg::integer("seed", "42", "random seed");
  seed.min = 0.0;
  return {
      young,
      friction,
      cfg::quantity("density", "kg/m^3", "2650 kg/m^3", "solid density"),
      seed,
      cfg::choice("mode", {"fixed", "velocity", "servo"}, "fixed", "how the wall moves"),
      cfg::boolean("rolling", "false", "rolling resistance on"),
      cfg::string("label", "sand", "name in the outputs"),
      cfg::vector3("gravity", "m/s^2", "[0, 0, -9.81]", "gravitational acceleration"),
      cfg::quantity_list("pressures", "Pa", "[100 kPa, 200 kPa]", "confining pressures"),
      cfg::node("stages", false, "loading stages"),
  };
}

const char* const kAllKeys = "young, friction, density, seed, mode, rolling, label, gravity, pressures, stages";

// Validates the "material" block of `text` as if read from test.yaml.
cfg::Params validate_material(const std::string& text) {
  const YAML::Node doc = YAML::Load(text);
  return cfg::validate(doc["material"], material_spec(), "test.yaml", "material");
}

// The ConfigError raised by validating `text`, or a failure when none is raised.
cfg::ConfigError material_error(const std::string& text) {
  try {
    validate_material(text);
  } catch (const cfg::ConfigError& e) {
    return e;
  }
  ADD_FAILURE() << "no ConfigError for:\n" << text;
  return cfg::ConfigError({}, "(none)");
}

class TempFile {
 public:
  TempFile(const std::string& name, const std::string& text)
      : path_(std::filesystem::path(testing::TempDir()) / ("frmdem_config_" + name)) {
    std::ofstream(path_) << text;
  }
  ~TempFile() { std::filesystem::remove(path_); }
  std::string path() const { return path_.string(); }

 private:
  std::filesystem::path path_;
};

}  // namespace

TEST(Config, GivenValuesAreConvertedToSiAndDefaultsFilled) {
  const auto p = validate_material(
      "material:\n"
      "  young: 70 GPa\n"
      "  friction: 30 %\n"
      "  gravity: [0, 0, -9.81 m/s^2]\n"
      "  seed: 1e3\n"
      "  stages:\n"
      "    - name: consolidate\n");
  EXPECT_DOUBLE_EQ(p.quantity("young"), 7e10);
  EXPECT_DOUBLE_EQ(p.quantity("friction"), 0.3);
  EXPECT_EQ(p.quantities("gravity"), (std::vector<double>{0.0, 0.0, -9.81}));
  EXPECT_EQ(p.integer("seed"), 1000);
  EXPECT_EQ(yaml_of(p, "stages")[0]["name"].Scalar(), "consolidate");
  EXPECT_TRUE(p.given("young"));
  EXPECT_TRUE(p.has("stages"));

  // Defaults, parsed with the same rules as the file.
  EXPECT_FALSE(p.given("density"));
  EXPECT_TRUE(p.has("density"));
  EXPECT_DOUBLE_EQ(p.quantity("density"), 2650.0);
  EXPECT_EQ(p.string("mode"), "fixed");
  EXPECT_FALSE(p.boolean("rolling"));
  EXPECT_EQ(p.string("label"), "sand");
  EXPECT_EQ(p.quantities("pressures"), (std::vector<double>{1e5, 2e5}));
  EXPECT_EQ(p.context(), "material");
}

TEST(Config, OptionalNodeWithoutValueIsAbsent) {
  const auto p = validate_material("material:\n  young: 1 GPa\n");
  EXPECT_FALSE(p.has("stages"));
  EXPECT_FALSE(p.given("stages"));
  EXPECT_TRUE(yaml_of(p, "stages").IsNull());
}

TEST(Config, WhereGivesValueLocationOrMapLocationWhenDefaulted) {
  const auto p = validate_material(
      "# material of the grains\n"
      "material:\n"
      "    friction: 0.25\n"
      "    young: 1 GPa\n");
  EXPECT_EQ(p.where("young").str(), "test.yaml:4:12");
  EXPECT_EQ(p.where("friction").str(), "test.yaml:3:15");
  EXPECT_EQ(p.where("density").str(), "test.yaml:3:5");  // defaulted: the map (its first key)
  EXPECT_EQ(p.map_location().line, 3);
  EXPECT_EQ(p.map_location().column, 5);
}

TEST(Config, UnknownKeyIsReportedAtTheKeyWithSuggestion) {
  const auto e = material_error(
      "material:\n"
      "  young: 1 GPa\n"
      "  frction: 0.3\n");
  EXPECT_EQ(e.where().line, 3);
  EXPECT_EQ(e.where().column, 3);
  EXPECT_EQ(std::string(e.what()), std::string("test.yaml:3:3: unknown key 'frction' in material; did you mean "
                                               "'friction'? expected one of: ") + kAllKeys);
}

TEST(Config, UnknownKeyFarFromAllNamesHasNoSuggestion) {
  const auto e = material_error("material:\n  young: 1 GPa\n  colour: red\n");
  EXPECT_EQ(std::string(e.what()),
            std::string("test.yaml:3:3: unknown key 'colour' in material; expected one of: ") + kAllKeys);
}

TEST(Config, WrongTypeIsReportedAtTheValue) {
  const auto e = material_error(
      "material:\n"
      "  young: [1, 2]\n");
  EXPECT_EQ(std::string(e.what()),
            "test.yaml:2:10: wrong type for 'young' in material: expected a pressure/stress in Pa, "
            "e.g. \"100 kPa\", got a list");
  const auto b = material_error("material:\n  young: 1 GPa\n  label: {a: 1}\n");
  EXPECT_EQ(std::string(b.what()), "test.yaml:3:10: wrong type for 'label' in material: expected a string, got a map");
}

TEST(Config, WrongDimensionIsReportedAtTheValue) {
  const auto e = material_error(
      "material:\n"
      "  density: 2.7 g/cm^3\n"
      "  young: 1 m\n");
  EXPECT_EQ(std::string(e.what()),
            "test.yaml:3:10: invalid value for 'young' in material: expected a pressure/stress in Pa "
            "(kg m^-1 s^-2), got \"1 m\" (length, m)");
}

TEST(Config, UnknownUnitIsReportedAtTheValue) {
  const auto e = material_error("material:\n  young: 70 GPaa\n");
  EXPECT_EQ(e.where().str(), "test.yaml:2:10");
  EXPECT_EQ(e.message().rfind("invalid value for 'young' in material: in \"70 GPaa\": unknown unit 'GPaa'", 0),
            0u)
      << e.message();
}

TEST(Config, NonNumberIsReportedAtTheValue) {
  const auto e = material_error("material:\n  young: stiff\n");
  EXPECT_EQ(std::string(e.what()),
            "test.yaml:2:10: invalid value for 'young' in material: expected a number, optionally with a unit "
            "(a pressure/stress in Pa, e.g. \"100 kPa\"), got \"stiff\"");
}

TEST(Config, EmptyValueIsReportedAtTheKey) {
  const auto e = material_error(
      "material:\n"
      "  young:\n"
      "  friction: 0.2\n");
  EXPECT_EQ(std::string(e.what()),
            "test.yaml:2:3: missing value for 'young' in material; expected a pressure/stress in Pa, "
            "e.g. \"100 kPa\", at least 0 Pa");
}

TEST(Config, MissingRequiredKeyIsReportedAtTheMap) {
  const auto e = material_error(
      "\n"
      "material:\n"
      "  friction: 0.2\n");
  EXPECT_EQ(std::string(e.what()),
            "test.yaml:3:3: missing required key 'young' in material (meaning: Young's modulus of the grains); "
            "expected a pressure/stress in Pa, e.g. \"100 kPa\", at least 0 Pa");
}

TEST(Config, OutOfRangeValuesNameTheBound) {
  const auto high = material_error("material:\n  young: 1 GPa\n  friction: 1.5\n");
  EXPECT_EQ(std::string(high.what()), "test.yaml:3:13: 'friction' in material must be at most 1, got 1.5");
  const auto low = material_error("material:\n  young: -5 MPa\n");
  EXPECT_EQ(std::string(low.what()), "test.yaml:2:10: 'young' in material must be at least 0 Pa, got \"-5 MPa\"");
  const auto seed = material_error("material:\n  young: 1 GPa\n  seed: -1\n");
  EXPECT_EQ(std::string(seed.what()), "test.yaml:3:9: 'seed' in material must be at least 0, got -1");
}

TEST(Config, BadChoiceListsTheChoices) {
  const auto e = material_error("material:\n  young: 1 GPa\n  mode: sevro\n");
  EXPECT_EQ(std::string(e.what()),
            "test.yaml:3:9: invalid value 'sevro' for 'mode' in material; did you mean 'servo'? "
            "expected one of: fixed, velocity, servo");
  const auto far = material_error("material:\n  young: 1 GPa\n  mode: pendulum\n");
  EXPECT_EQ(std::string(far.what()),
            "test.yaml:3:9: invalid value 'pendulum' for 'mode' in material; expected one of: fixed, velocity, servo");
}

TEST(Config, NonIntegerAndNonBooleanAreRejected) {
  const auto i = material_error("material:\n  young: 1 GPa\n  seed: 1.5\n");
  EXPECT_EQ(std::string(i.what()),
            "test.yaml:3:9: invalid value for 'seed' in material: expected an integer, got \"1.5\"");
  const auto b = material_error("material:\n  young: 1 GPa\n  rolling: maybe\n");
  EXPECT_EQ(std::string(b.what()),
            "test.yaml:3:12: invalid value for 'rolling' in material: expected true or false, got \"maybe\"");
}

TEST(Config, Vector3NeedsExactlyThreeQuantities) {
  const auto count = material_error("material:\n  young: 1 GPa\n  gravity: [0, -9.81]\n");
  EXPECT_EQ(std::string(count.what()),
            "test.yaml:3:12: wrong number of values for 'gravity' in material: expected 3 values [x, y, z], got 2");
  // An element error points at the element itself.
  const auto item = material_error("material:\n  young: 1 GPa\n  gravity: [0, 0, 1 Pa]\n");
  EXPECT_EQ(std::string(item.what()),
            "test.yaml:3:19: invalid value for 'gravity[2]' in material: expected an acceleration in m/s^2 "
            "(m s^-2), got \"1 Pa\" (pressure/stress, kg m^-1 s^-2)");
}

TEST(Config, NonMapBlockIsReportedWithTheKeys) {
  const auto e = material_error("material: 5\n");
  EXPECT_EQ(std::string(e.what()),
            std::string("test.yaml:1:11: expected a map of material settings (keys: ") + kAllKeys + "), got \"5\"");
}

TEST(Config, DuplicateKeyIsReportedAtTheSecondOne) {
  const auto e = material_error("material:\n  young: 1 GPa\n  young: 2 GPa\n");
  EXPECT_EQ(std::string(e.what()),
            "test.yaml:3:3: duplicate key 'young' in material (first given at line 2, column 3)");
}

TEST(Config, IgnoredKeysPassThroughUnchecked) {
  const YAML::Node doc = YAML::Load("layout:\n  type: dfm\n  young: 1 GPa\n");
  const auto p = cfg::validate(doc["layout"], material_spec(), "test.yaml", "layout (dfm)", {"type"});
  EXPECT_TRUE(p.given("type"));
  EXPECT_EQ(yaml_of(p, "type").Scalar(), "dfm");
  EXPECT_THROW((void)p.string("type"), std::logic_error);
}

TEST(Config, EmptyBlockUsesDefaults) {
  std::vector<cfg::ParamSpec> spec{cfg::quantity("radius", "m", "1 mm", "radius")};
  const YAML::Node doc = YAML::Load("walls:\n");
  const auto p = cfg::validate(doc["walls"], spec, "test.yaml", "walls");
  EXPECT_DOUBLE_EQ(p.quantity("radius"), 1e-3);
}

TEST(Config, FailThrowsAtTheValueOrAtTheMap) {
  const auto p = validate_material("material:\n  young: 1 GPa\n");
  try {
    p.fail("young", "too soft for this test");
    FAIL() << "fail() returned";
  } catch (const cfg::ConfigError& e) {
    EXPECT_EQ(std::string(e.what()), "test.yaml:2:10: too soft for this test");
    EXPECT_EQ(e.message(), "too soft for this test");
  }
  try {
    p.fail("density", "defaulted");
    FAIL() << "fail() returned";
  } catch (const cfg::ConfigError& e) {
    EXPECT_EQ(std::string(e.what()), "test.yaml:2:3: defaulted");
  }
}

TEST(Config, AccessorMisuseIsALogicError) {
  const auto p = validate_material("material:\n  young: 1 GPa\n");
  EXPECT_THROW((void)p.quantity("youngs"), std::logic_error);
  EXPECT_THROW((void)p.integer("young"), std::logic_error);
  EXPECT_THROW((void)p.boolean("mode"), std::logic_error);
  EXPECT_THROW((void)p.has("nothing"), std::logic_error);
  try {
    (void)p.string("young");
    FAIL() << "string() on a quantity returned";
  } catch (const std::logic_error& e) {
    EXPECT_STREQ(e.what(), "Params::string('young'): 'young' in material is declared as a quantity");
  }
  const cfg::Params empty;
  EXPECT_THROW((void)empty.quantity("young"), std::logic_error);
}

TEST(Config, InvalidDefaultIsALogicError) {
  std::vector<cfg::ParamSpec> spec{cfg::quantity("radius", "m", "1 kPa", "radius")};
  EXPECT_THROW(cfg::validate(YAML::Node(), spec, "test.yaml", "walls"), std::logic_error);
}

TEST(Config, ResolvedHoldsEveryKeyInSiAndRoundTrips) {
  const YAML::Node doc = YAML::Load(
      "layout:\n"
      "  type: dfm\n"
      "  young: 70 GPa\n"
      "  friction: 30 %\n"
      "  pressures: [50 kPa, 0.1 MPa, 1e6]\n"
      "  stages: {consolidate: 100 kPa}\n");
  const auto p = cfg::validate(doc["layout"], material_spec(), "test.yaml", "layout", {"type"});
  const YAML::Node r = resolved(p);
  ASSERT_TRUE(r.IsMap());
  EXPECT_EQ(r.size(), 11u);  // ten declared keys plus the pass-through "type"
  EXPECT_EQ(r.begin()->first.Scalar(), "type");
  EXPECT_EQ(r["type"].Scalar(), "dfm");
  EXPECT_DOUBLE_EQ(r["young"].as<double>(), 7e10);
  EXPECT_EQ(r["friction"].as<double>(), 0.3);
  EXPECT_DOUBLE_EQ(r["density"].as<double>(), 2650.0);
  EXPECT_EQ(r["seed"].as<long long>(), 42);
  EXPECT_EQ(r["mode"].Scalar(), "fixed");
  EXPECT_FALSE(r["rolling"].as<bool>());
  EXPECT_EQ(r["label"].Scalar(), "sand");
  EXPECT_EQ(r["gravity"].as<std::vector<double>>(), (std::vector<double>{0.0, 0.0, -9.81}));
  EXPECT_EQ(r["pressures"].as<std::vector<double>>(), (std::vector<double>{5e4, 1e5, 1e6}));
  EXPECT_EQ(r["stages"]["consolidate"].Scalar(), "100 kPa");

  // Written out and read back, the resolved map validates to the same values.
  const YAML::Node again = YAML::Load(YAML::Dump(r));
  const auto q = cfg::validate(again, material_spec(), "config.resolved.yaml", "layout", {"type"});
  EXPECT_EQ(q.quantity("young"), p.quantity("young"));
  EXPECT_EQ(q.quantity("friction"), p.quantity("friction"));
  EXPECT_EQ(q.quantity("density"), p.quantity("density"));
  EXPECT_EQ(q.integer("seed"), 42);
  EXPECT_EQ(q.string("mode"), "fixed");
  EXPECT_EQ(q.quantities("pressures"), p.quantities("pressures"));
  EXPECT_EQ(q.quantities("gravity"), p.quantities("gravity"));
  EXPECT_EQ(yaml_of(q, "stages")["consolidate"].Scalar(), "100 kPa");
  EXPECT_TRUE(q.given("density"));
}

TEST(Config, ResolvedWritesAbsentOptionalAsNull) {
  const auto p = validate_material("material:\n  young: 1 GPa\n");
  const YAML::Node r = resolved(p);
  ASSERT_TRUE(r["stages"].IsDefined());
  EXPECT_TRUE(r["stages"].IsNull());
}

TEST(Config, DescribeStatesTheExpectation) {
  EXPECT_EQ(cfg::describe(cfg::quantity("p", "Pa", "1", "")), "a pressure/stress in Pa, e.g. \"100 kPa\"");
  EXPECT_EQ(cfg::describe(cfg::quantity("d", "m", "1", "")), "a length in m, e.g. \"1 mm\"");
  EXPECT_EQ(cfg::describe(cfg::quantity("rho", "kg/m^3", "1", "")), "a density in kg/m^3, e.g. \"2650 kg/m^3\"");
  EXPECT_EQ(cfg::describe(cfg::quantity("phi", "deg", "1", "")), "an angle (bare numbers are radians), e.g. \"30 deg\"");
  EXPECT_EQ(cfg::describe(cfg::quantity("k", "N/m^4", "1", "")), "a quantity in N/m^4 (kg m^-3 s^-2), e.g. \"1 N/m^4\"");
  auto mu = cfg::quantity("mu", "", "0.5", "");
  mu.min = 0.0;
  mu.max = 1.0;
  EXPECT_EQ(cfg::describe(mu), "a dimensionless number, between 0 and 1");
  auto sigma = cfg::quantity("s", "MPa", "1", "");
  sigma.min = 1e6;
  EXPECT_EQ(cfg::describe(sigma), "a pressure/stress in MPa, e.g. \"100 kPa\", at least 1 MPa");
  EXPECT_EQ(cfg::describe(cfg::choice("mode", {"fixed", "velocity", "servo"}, "fixed", "")),
            "one of: fixed, velocity, servo");
  EXPECT_EQ(cfg::describe(cfg::integer("n", "1", "")), "an integer");
  EXPECT_EQ(cfg::describe(cfg::boolean("b", "true", "")), "true or false");
  EXPECT_EQ(cfg::describe(cfg::string("s", "x", "")), "a string");
  EXPECT_EQ(cfg::describe(cfg::vector3("g", "m/s^2", "[0,0,0]", "")),
            "a list of 3 values [x, y, z], each an acceleration in m/s^2, e.g. \"9.81 m/s^2\"");
  EXPECT_EQ(cfg::describe(cfg::quantity_list("p", "Pa", "[]", "")),
            "a list of values, each a pressure/stress in Pa, e.g. \"100 kPa\"");
}

TEST(Config, HelperConstructorsFillTheSpec) {
  const auto q = cfg::quantity("young", "Pa", "70 GPa", "stiffness");
  EXPECT_EQ(q.kind, cfg::Kind::Quantity);
  EXPECT_EQ(q.unit, "Pa");
  EXPECT_EQ(q.default_value, std::optional<std::string>("70 GPa"));
  EXPECT_EQ(q.meaning, "stiffness");
  EXPECT_EQ(cfg::vector3("g", "m/s^2", std::nullopt, "").kind, cfg::Kind::Vector3);
  EXPECT_EQ(cfg::quantity_list("p", "Pa", std::nullopt, "").kind, cfg::Kind::QuantityList);
  const auto c = cfg::choice("mode", {"a", "b"}, "a", "");
  EXPECT_EQ(c.kind, cfg::Kind::Choice);
  EXPECT_EQ(c.choices, (std::vector<std::string>{"a", "b"}));
  EXPECT_FALSE(cfg::node("stages", true, "").default_value.has_value());
  EXPECT_TRUE(cfg::node("stages", false, "").default_value.has_value());
}

TEST(Config, LocationOfUsesOneBasedLineAndColumn) {
  const YAML::Node doc = YAML::Load("a:\n  b: [1, 22]\n");
  const auto loc = cfg::location_of(doc["a"]["b"][1], "x.yaml");
  EXPECT_EQ(loc.line, 2);
  EXPECT_EQ(loc.column, 10);
  EXPECT_EQ(loc.str(), "x.yaml:2:10");
  EXPECT_EQ(cfg::location_of(YAML::Node(), "x.yaml").line, 0);
  EXPECT_EQ(cfg::location_of(YAML::Node(), "x.yaml").str(), "x.yaml");
}

TEST(Config, LoadFileReportsSyntaxErrorLocation) {
  const TempFile f("syntax.yaml",
                   "material:\n"
                   "  young: 1 GPa\n"
                   "   friction: 0.3\n");
  try {
    cfg::load_file(f.path());
    FAIL() << "no error for a syntax error";
  } catch (const cfg::ConfigError& e) {
    EXPECT_EQ(e.where().line, 3);
    EXPECT_EQ(e.where().column, 12);
    EXPECT_EQ(std::string(e.what()), f.path() + ":3:12: YAML syntax error: illegal map value");
  }
  const TempFile g("flow.yaml", "pressures: [1, 2\nmode: servo\n");
  try {
    cfg::load_file(g.path());
    FAIL() << "no error for an unclosed list";
  } catch (const cfg::ConfigError& e) {
    EXPECT_EQ(std::string(e.what()), g.path() + ":2:5: YAML syntax error: end of sequence flow not found");
  }
}

TEST(Config, LoadFileThenValidateNamesThePath) {
  const TempFile f("good.yaml", "material:\n  young: 70 GPa\n  mode: sevro\n");
  const YAML::Node doc = cfg::load_file(f.path());
  EXPECT_EQ(doc["material"]["young"].Scalar(), "70 GPa");
  try {
    cfg::validate(doc["material"], material_spec(), f.path(), "material");
    FAIL() << "no error for a bad choice";
  } catch (const cfg::ConfigError& e) {
    EXPECT_EQ(e.where().file, f.path());
    EXPECT_EQ(e.where().str(), f.path() + ":3:9");
  }
}

TEST(Config, LoadFileOfMissingFileSaysCannotOpen) {
  const std::string path = (std::filesystem::path(testing::TempDir()) / "frmdem_no_such_file.yaml").string();
  try {
    cfg::load_file(path);
    FAIL() << "no error for a missing file";
  } catch (const cfg::ConfigError& e) {
    EXPECT_EQ(e.where().line, 0);
    EXPECT_EQ(e.message(), "cannot open file (No such file or directory)");
    EXPECT_EQ(std::string(e.what()), path + ": cannot open file (No such file or directory)");
  }
}
