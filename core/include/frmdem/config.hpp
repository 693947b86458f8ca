// Configuration: quantities with units, parameter declarations, validation
// with file:line:column errors. Built on yaml-cpp.
#pragma once
#include <yaml-cpp/yaml.h>

#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

namespace frmdem::config {

// Where something is in a YAML file (1-based line and column).
struct Location {
  std::string file;
  int line = 0;
  int column = 0;
  std::string str() const;  // "file:line:column"
};

Location location_of(const YAML::Node& node, const std::string& file);

// A file's top node must be a map: otherwise a ConfigError at the node, or at
// 1:1 for a file with no YAML content (empty, only comments).
// The text of a single value; a ConfigError at the node when it is a list or a map.
std::string scalar_text(const YAML::Node& node, const std::string& file, const std::string& what);

void require_map_root(const YAML::Node& root, const std::string& file, const std::string& expected);

// Every configuration error: what() is "file:line:column: message".
class ConfigError : public std::runtime_error {
 public:
  ConfigError(const Location& where, const std::string& message);
  ConfigError(const ConfigError&) = default;
  // Out of line: the vtable and typeinfo live in libfrmdem, so an error thrown
  // by a plugin does not point into the plugin's library once it is unloaded.
  ~ConfigError() override;
  const Location& where() const { return where_; }
  const std::string& message() const { return message_; }

 private:
  Location where_;
  std::string message_;
};

// ---- Units -------------------------------------------------------------

// Physical dimension as exponents of kg, m, s, K, A (angles are dimensionless).
struct Dimension {
  int kg = 0, m = 0, s = 0, K = 0, A = 0;
  bool operator==(const Dimension&) const = default;
  std::string str() const;  // e.g. "kg m^-3"
};

// Parses a unit expression ("MPa", "kg/m^3", "m/s^2", "1/s", "N*m", "deg",
// "%", "1" or "" for dimensionless) into factor-to-SI and dimension. Throws
// std::invalid_argument with a description on an unknown unit.
struct Unit {
  double factor = 1.0;
  Dimension dim;
};
Unit parse_unit(const std::string& expr);

// Parses a number with an optional unit ("500 MPa", "1mm", "2790 kg/m^3",
// "5e8", "30 %") and converts it to SI for the expected unit `unit`
// (a unit expression as for parse_unit; "" for dimensionless).
// A bare number is taken as already in SI. Throws std::invalid_argument
// saying what was expected on a bad number, unknown unit or wrong dimension.
double parse_quantity(const std::string& text, const std::string& unit);

// ---- Parameter declarations ---------------------------------------------

enum class Kind {
  Quantity,      // number or "number unit", stored in SI of `unit`
  Integer,       // whole number
  String,        // free text
  Bool,          // true/false
  Choice,        // one of `choices`
  QuantityList,  // YAML sequence of quantities (any length)
  Vector3,       // YAML sequence of exactly 3 quantities
  Node,          // free-form sub-tree; the owner validates it
};

struct ParamSpec {
  std::string name;
  Kind kind = Kind::Quantity;
  std::string unit;                          // for Quantity / QuantityList / Vector3; "" dimensionless
  std::optional<std::string> default_value;  // YAML text of the default; nullopt = required
  std::string meaning;                       // one line for `frmdem plugins` and docs
  std::vector<std::string> choices;          // for Choice
  std::optional<double> min, max;            // optional bounds (SI) for Quantity/Integer
};

// Convenience constructors for declarations.
ParamSpec quantity(std::string name, std::string unit, std::optional<std::string> def, std::string meaning);
ParamSpec integer(std::string name, std::optional<std::string> def, std::string meaning);
ParamSpec string(std::string name, std::optional<std::string> def, std::string meaning);
ParamSpec boolean(std::string name, std::optional<std::string> def, std::string meaning);
ParamSpec choice(std::string name, std::vector<std::string> choices, std::optional<std::string> def,
                 std::string meaning);
ParamSpec vector3(std::string name, std::string unit, std::optional<std::string> def, std::string meaning);
ParamSpec quantity_list(std::string name, std::string unit, std::optional<std::string> def, std::string meaning);
ParamSpec node(std::string name, bool required, std::string meaning);

// Validated values of one YAML map against a declaration, defaults filled in.
class Params {
 public:
  Params() = default;

  bool has(const std::string& name) const;  // given or defaulted
  bool given(const std::string& name) const;  // present in the file
  double quantity(const std::string& name) const;
  long long integer(const std::string& name) const;
  const std::string& string(const std::string& name) const;  // String or Choice
  bool boolean(const std::string& name) const;
  std::vector<double> quantities(const std::string& name) const;  // QuantityList or Vector3
  const YAML::Node& node(const std::string& name) const;           // Node (or the raw node of any key)
  Location where(const std::string& name) const;                    // of the value, or of the map if defaulted
  const Location& map_location() const { return where_; }
  const std::string& context() const { return context_; }  // e.g. "boundaries[1] (platen)"

  // The resolved map (defaults filled in, quantities in SI numbers) for config.resolved.yaml.
  YAML::Node resolved() const;

  // An error at the value of `name` (or at the map when defaulted).
  [[noreturn]] void fail(const std::string& name, const std::string& message) const;

 private:
  friend Params validate(const YAML::Node&, const std::vector<ParamSpec>&, const std::string&,
                         const std::string&, const std::vector<std::string>&);
  struct Value;
  std::vector<ParamSpec> specs_;
  std::vector<std::shared_ptr<Value>> values_;
  Location where_;
  std::string context_;
  const Value* find(const std::string& name) const;
};

// Validates `map` (must be a YAML map) against `spec`: unknown keys (with a
// "did you mean" hint when close), wrong types, bad units, out-of-range and
// missing values are ConfigErrors naming file:line:column and what was
// expected. Keys listed in `ignore` are skipped (e.g. "type").
Params validate(const YAML::Node& map, const std::vector<ParamSpec>& spec, const std::string& file,
                const std::string& context, const std::vector<std::string>& ignore = {});

// Loads a YAML file; a syntax error becomes a ConfigError with its location.
YAML::Node load_file(const std::string& path);

// Human-readable form of a spec's expectation ("a pressure in Pa, e.g. \"100 kPa\"").
std::string describe(const ParamSpec& spec);

}  // namespace frmdem::config
