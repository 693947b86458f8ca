// Parameter declarations and their validated values: how the kernel, the run
// file's sections and every plugin say what they take (name, kind, unit,
// default, bounds, meaning), and what they get back. Crosses the plugin
// boundary (see frmdem/plugin/plugin.hpp); knows nothing of YAML, which
// frmdem/config/yaml.hpp reads into these.
#pragma once
#include <frmdem/config/error.hpp>

#include <memory>
#include <optional>
#include <string>
#include <vector>

namespace frmdem::config {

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
// The same declaration with bounds (SI): bounded(quantity(...), 0) is >= 0.
ParamSpec bounded(ParamSpec s, std::optional<double> lo, std::optional<double> hi = std::nullopt);

// A default taken from a struct's own default (so it is written once): the
// value in `unit` ("0.08 GPa" for 8e7 and "GPa"), or in SI when that text
// would not read back to exactly the same double.
std::string default_of(double si, const std::string& unit);

// Human-readable form of a spec's expectation ("a pressure in Pa, e.g. \"100 kPa\"").
std::string describe(const ParamSpec& spec);
// Its bounds alone, in its unit ("at least 0 m", "between 0.01 and 1"; "" without).
std::string bounds_of(const ParamSpec& spec);

struct ParamsAccess;

// Validated values of one map against a declaration, defaults filled in.
class Params {
 public:
  Params() = default;

  bool has(const std::string& name) const;    // given or defaulted
  bool given(const std::string& name) const;  // present in the file
  double quantity(const std::string& name) const;
  long long integer(const std::string& name) const;
  const std::string& string(const std::string& name) const;  // String or Choice
  bool boolean(const std::string& name) const;
  std::vector<double> quantities(const std::string& name) const;  // QuantityList or Vector3
  Location where(const std::string& name) const;  // of the value, or of the map if defaulted
  const Location& map_location() const { return where_; }
  const std::string& context() const { return context_; }  // e.g. "boundaries[1] (platen)"

  // A copy with quantity `name` set to `si`, checked against its bounds (a
  // ConfigError at the declaration's map when outside): settings the run
  // derives, validated once and then only given new numbers.
  Params with_quantity(const std::string& name, double si) const;

  // An error at the value of `name` (or at the map when defaulted).
  [[noreturn]] void fail(const std::string& name, const std::string& message) const;

  struct Value;  // defined inside libfrmdem

 private:
  friend struct ParamsAccess;  // the YAML reader (config/yaml.hpp)
  std::vector<ParamSpec> specs_;
  std::vector<std::shared_ptr<Value>> values_;
  Location where_;
  std::string context_;
  const Value* find(const std::string& name) const;
};

}  // namespace frmdem::config
