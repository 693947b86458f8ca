// Parameter declarations and the accessors of validated values.
#include <frmdem/config/params.hpp>
#include <frmdem/config/suggest.hpp>
#include <frmdem/config/units.hpp>

#include "config/params_value.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace frmdem::config {

// ---- Declarations ----------------------------------------------------------

ParamSpec quantity(std::string name, std::string unit, std::optional<std::string> def, std::string meaning) {
  ParamSpec s;
  s.name = std::move(name);
  s.kind = Kind::Quantity;
  s.unit = std::move(unit);
  s.default_value = std::move(def);
  s.meaning = std::move(meaning);
  return s;
}

ParamSpec integer(std::string name, std::optional<std::string> def, std::string meaning) {
  ParamSpec s;
  s.name = std::move(name);
  s.kind = Kind::Integer;
  s.default_value = std::move(def);
  s.meaning = std::move(meaning);
  return s;
}

ParamSpec string(std::string name, std::optional<std::string> def, std::string meaning) {
  ParamSpec s;
  s.name = std::move(name);
  s.kind = Kind::String;
  s.default_value = std::move(def);
  s.meaning = std::move(meaning);
  return s;
}

ParamSpec boolean(std::string name, std::optional<std::string> def, std::string meaning) {
  ParamSpec s;
  s.name = std::move(name);
  s.kind = Kind::Bool;
  s.default_value = std::move(def);
  s.meaning = std::move(meaning);
  return s;
}

ParamSpec choice(std::string name, std::vector<std::string> choices, std::optional<std::string> def,
                 std::string meaning) {
  ParamSpec s;
  s.name = std::move(name);
  s.kind = Kind::Choice;
  s.choices = std::move(choices);
  s.default_value = std::move(def);
  s.meaning = std::move(meaning);
  return s;
}

ParamSpec vector3(std::string name, std::string unit, std::optional<std::string> def, std::string meaning) {
  ParamSpec s = quantity(std::move(name), std::move(unit), std::move(def), std::move(meaning));
  s.kind = Kind::Vector3;
  return s;
}

ParamSpec quantity_list(std::string name, std::string unit, std::optional<std::string> def, std::string meaning) {
  ParamSpec s = quantity(std::move(name), std::move(unit), std::move(def), std::move(meaning));
  s.kind = Kind::QuantityList;
  return s;
}

ParamSpec node(std::string name, bool required, std::string meaning) {
  ParamSpec s;
  s.name = std::move(name);
  s.kind = Kind::Node;
  // An empty default loads as null: optional, and has() stays false when absent.
  if (!required) s.default_value = "";
  s.meaning = std::move(meaning);
  return s;
}

ParamSpec bounded(ParamSpec s, std::optional<double> lo, std::optional<double> hi) {
  s.min = lo;
  s.max = hi;
  return s;
}

std::string default_of(double si, const std::string& unit) {
  const Unit u = parse_unit(unit);
  const std::string text = unit.empty() ? format_number(si) : fmt::format("{} {}", format_number(si / u.factor), unit);
  try {
    if (parse_quantity(text, unit) == si) return text;
  } catch (const std::invalid_argument&) {
  }
  return format_number(si);
}

namespace {

const char* kind_name(Kind k) {
  switch (k) {
    case Kind::Quantity: return "quantity";
    case Kind::Integer: return "integer";
    case Kind::String: return "string";
    case Kind::Bool: return "boolean";
    case Kind::Choice: return "choice";
    case Kind::QuantityList: return "quantity list";
    case Kind::Vector3: return "3-vector";
    case Kind::Node: return "node";
  }
  return "unknown kind";
}

std::string bounds_phrase(const ParamSpec& spec) {
  if (spec.min && spec.max)
    return fmt::format(", between {} and {}", detail::bound_text(*spec.min, spec), detail::bound_text(*spec.max, spec));
  if (spec.min) return fmt::format(", at least {}", detail::bound_text(*spec.min, spec));
  if (spec.max) return fmt::format(", at most {}", detail::bound_text(*spec.max, spec));
  return {};
}

}  // namespace

namespace detail {

bool has_unit(Kind k) { return k == Kind::Quantity || k == Kind::QuantityList || k == Kind::Vector3; }

std::string bound_text(double si, const ParamSpec& spec) {
  if (!has_unit(spec.kind) || spec.unit.empty()) return format_number(si);
  const Unit u = parse_unit(spec.unit);
  return fmt::format("{} {}", format_number(si / u.factor), spec.unit);
}

const ParamSpec* spec_named(const std::vector<ParamSpec>& specs, const std::string& name) {
  for (const auto& s : specs)
    if (s.name == name) return &s;
  return nullptr;
}

// Accessor misuse is a programming error in the caller, not a user error.
void check_access(const ParamSpec* spec, bool declared_extra, bool present, const std::string& name,
                  const std::string& context, std::initializer_list<Kind> kinds, const char* accessor) {
  const std::string where = context.empty() ? "the configuration" : context;
  if (!spec) {
    if (declared_extra)
      throw std::logic_error(fmt::format("Params::{}('{}'): '{}' is a pass-through key in {}; use node()",
                                         accessor, name, name, where));
    throw std::logic_error(fmt::format("Params::{}('{}'): no parameter '{}' is declared in {}", accessor, name,
                                       name, where));
  }
  if (std::find(kinds.begin(), kinds.end(), spec->kind) == kinds.end())
    throw std::logic_error(fmt::format("Params::{}('{}'): '{}' in {} is declared as a {}", accessor, name, name,
                                       where, kind_name(spec->kind)));
  if (!present)
    throw std::logic_error(fmt::format("Params::{}('{}'): optional '{}' in {} has no value; check has() first",
                                       accessor, name, name, where));
}

}  // namespace detail

std::string bounds_of(const ParamSpec& spec) {
  const std::string b = bounds_phrase(spec);
  return b.empty() ? b : b.substr(2);  // without the leading ", "
}

std::string describe(const ParamSpec& spec) {
  switch (spec.kind) {
    case Kind::Quantity: return expectation(spec.unit) + bounds_phrase(spec);
    case Kind::Integer: return "an integer" + bounds_phrase(spec);
    case Kind::String: return "a string";
    case Kind::Bool: return "true or false";
    case Kind::Choice: return "one of: " + join(spec.choices);
    case Kind::QuantityList: return "a list of values, each " + expectation(spec.unit) + bounds_phrase(spec);
    case Kind::Vector3:
      return "a list of 3 values [x, y, z], each " + expectation(spec.unit) + bounds_phrase(spec);
    case Kind::Node: return "a YAML block (map, list or value)";
  }
  return "a value";
}

// ---- Params ---------------------------------------------------------------

const Params::Value* Params::find(const std::string& name) const {
  for (const auto& v : values_)
    if (v->name == name) return v.get();
  return nullptr;
}

bool Params::has(const std::string& name) const {
  const Value* v = find(name);
  if (!v) detail::check_access(nullptr, false, false, name, context_, {}, "has");
  return v->present;
}

bool Params::given(const std::string& name) const {
  const Value* v = find(name);
  if (!v) detail::check_access(nullptr, false, false, name, context_, {}, "given");
  return v->given;
}

double Params::quantity(const std::string& name) const {
  const Value* v = find(name);
  detail::check_access(detail::spec_named(specs_, name), v && v->extra, v && v->present, name, context_, {Kind::Quantity}, "quantity");
  return v->data.q;
}

long long Params::integer(const std::string& name) const {
  const Value* v = find(name);
  detail::check_access(detail::spec_named(specs_, name), v && v->extra, v && v->present, name, context_, {Kind::Integer}, "integer");
  return v->data.i;
}

const std::string& Params::string(const std::string& name) const {
  const Value* v = find(name);
  detail::check_access(detail::spec_named(specs_, name), v && v->extra, v && v->present, name, context_,
               {Kind::String, Kind::Choice}, "string");
  return v->data.s;
}

bool Params::boolean(const std::string& name) const {
  const Value* v = find(name);
  detail::check_access(detail::spec_named(specs_, name), v && v->extra, v && v->present, name, context_, {Kind::Bool}, "boolean");
  return v->data.b;
}

std::vector<double> Params::quantities(const std::string& name) const {
  const Value* v = find(name);
  detail::check_access(detail::spec_named(specs_, name), v && v->extra, v && v->present, name, context_,
               {Kind::QuantityList, Kind::Vector3}, "quantities");
  return v->data.list;
}

Location Params::where(const std::string& name) const {
  const Value* v = find(name);
  if (!v) detail::check_access(nullptr, false, false, name, context_, {}, "where");
  return v->given ? v->loc : where_;
}

void Params::fail(const std::string& name, const std::string& message) const {
  throw ConfigError(where(name), message);
}

Params Params::with_quantity(const std::string& name, double si) const {
  const Value* v = find(name);
  const ParamSpec* spec = detail::spec_named(specs_, name);
  detail::check_access(spec, v && v->extra, true, name, context_, {Kind::Quantity}, "with_quantity");
  if ((spec->min && si < *spec->min) || (spec->max && si > *spec->max) || !std::isfinite(si))
    throw ConfigError(where_, fmt::format("'{}' in {} would be {}, outside {}", name, context_, format_number(si),
                                          describe(*spec)));
  Params out = *this;
  for (auto& value : out.values_) {
    if (value->name != name) continue;
    auto copy = std::make_shared<Value>(*value);
    copy->data.q = si;
    copy->present = true;
    value = std::move(copy);
  }
  return out;
}

}  // namespace frmdem::config
