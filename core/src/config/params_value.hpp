// What libfrmdem keeps of one parameter's value (shared by the accessors and
// the YAML reader; not part of the public API).
#pragma once
#include <frmdem/config/params.hpp>

#include <yaml-cpp/yaml.h>

#include <string>
#include <vector>

namespace frmdem::config {

// Parsed value of one parameter; which member is used depends on the kind.
struct Parsed {
  double q = 0.0;
  long long i = 0;
  bool b = false;
  std::string s;
  std::vector<double> list;
};

struct Params::Value {
  std::string name;
  bool given = false;    // written in the file
  bool present = false;  // given or defaulted
  bool extra = false;    // a key from `ignore`: passed through untouched
  YAML::Node raw;        // as written, or the parsed default
  Location loc;          // of the value (of the key when the value is empty)
  Parsed data;
};

struct ParamsAccess {
  static Params make(std::vector<ParamSpec> specs, std::string context, Location where) {
    Params p;
    p.specs_ = std::move(specs);
    p.context_ = std::move(context);
    p.where_ = std::move(where);
    return p;
  }
  static std::vector<std::shared_ptr<Params::Value>>& values(Params& p) { return p.values_; }
  static const std::vector<std::shared_ptr<Params::Value>>& values(const Params& p) { return p.values_; }
  static const std::vector<ParamSpec>& specs(const Params& p) { return p.specs_; }
  static const Params::Value* find(const Params& p, const std::string& name) { return p.find(name); }
};

namespace detail {
bool has_unit(Kind k);
// A bound in the declaration's unit ("1e-06 m").
std::string bound_text(double si, const ParamSpec& spec);
// An error of the caller's code (not of the file): the accessor used does not fit the declaration.
void check_access(const ParamSpec* spec, bool declared_extra, bool present, const std::string& name,
                  const std::string& context, std::initializer_list<Kind> kinds, const char* accessor);
const ParamSpec* spec_named(const std::vector<ParamSpec>& specs, const std::string& name);
}  // namespace detail

}  // namespace frmdem::config
