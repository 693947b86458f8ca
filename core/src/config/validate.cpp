// Reading YAML into Params: conversion of each value, validation of a map
// against its declaration, and file loading, with file:line:column errors.
#include <frmdem/config/suggest.hpp>
#include <frmdem/config/units.hpp>
#include <frmdem/config/yaml.hpp>

#include "config/params_value.hpp"

#include <fmt/format.h>

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <charconv>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>

namespace frmdem::config {

Location location_of(const YAML::Node& node, const std::string& file) {
  Location loc{file, 0, 0};
  if (!node.IsDefined()) return loc;  // also guards against yaml-cpp's invalid "zombie" nodes
  const YAML::Mark m = node.Mark();
  if (m.is_null()) return loc;
  loc.line = m.line + 1;  // yaml-cpp marks are 0-based
  loc.column = m.column + 1;
  return loc;
}

std::string scalar_text(const YAML::Node& node, const std::string& file, const std::string& what) {
  if (!node.IsScalar()) throw ConfigError(location_of(node, file), what + " must be a single value, not a list or a map");
  return node.as<std::string>();
}

void require_map_root(const YAML::Node& root, const std::string& file, const std::string& expected) {
  if (root.IsMap()) return;
  Location at = location_of(root, file);
  if (at.line == 0) throw ConfigError({file, 1, 1}, "the file has no YAML content; " + expected);
  throw ConfigError(at, expected);
}

namespace {

std::string got_phrase(const YAML::Node& n) {
  switch (n.Type()) {
    case YAML::NodeType::Map: return "a map";
    case YAML::NodeType::Sequence: return "a list";
    case YAML::NodeType::Scalar: return fmt::format("\"{}\"", n.Scalar());
    default: return "nothing";
  }
}

// Shows what the user wrote: bare numbers as they are, anything with a unit quoted.
std::string shown_text(const std::string& text) {
  const bool has_unit_text = std::any_of(text.begin(), text.end(), [](char c) {
    return std::isalpha(static_cast<unsigned char>(c)) || c == '%' || static_cast<unsigned char>(c) >= 0x80;
  });
  return has_unit_text ? fmt::format("\"{}\"", text) : text;
}

// What every conversion needs to word its errors.
struct Site {
  const std::string& file;
  const std::string& ctx;
};

void check_bounds(const ParamSpec& spec, double x, const std::string& text, const std::string& label,
                  const Site& site, const Location& loc) {
  if (spec.min && x < *spec.min)
    throw ConfigError(loc, fmt::format("'{}' in {} must be at least {}, got {}", label, site.ctx,
                                       detail::bound_text(*spec.min, spec), shown_text(text)));
  if (spec.max && x > *spec.max)
    throw ConfigError(loc, fmt::format("'{}' in {} must be at most {}, got {}", label, site.ctx,
                                       detail::bound_text(*spec.max, spec), shown_text(text)));
}

double read_quantity(const ParamSpec& spec, const YAML::Node& v, const std::string& label, const Site& site,
                     const Location& loc) {
  if (v.IsNull())
    throw ConfigError(loc, fmt::format("missing value for '{}' in {}; expected {}", label, site.ctx,
                                       expectation(spec.unit)));
  if (!v.IsScalar())
    throw ConfigError(loc, fmt::format("wrong type for '{}' in {}: expected {}, got {}", label, site.ctx,
                                       expectation(spec.unit), got_phrase(v)));
  double x = 0.0;
  try {
    x = parse_quantity(v.Scalar(), spec.unit);
  } catch (const std::invalid_argument& e) {
    throw ConfigError(loc, fmt::format("invalid value for '{}' in {}: {}", label, site.ctx, e.what()));
  }
  check_bounds(spec, x, v.Scalar(), label, site, loc);
  return x;
}

std::optional<long long> parse_integer(std::string_view t) {
  while (!t.empty() && std::isspace(static_cast<unsigned char>(t.front()))) t.remove_prefix(1);
  while (!t.empty() && std::isspace(static_cast<unsigned char>(t.back()))) t.remove_suffix(1);
  if (!t.empty() && t.front() == '+') t.remove_prefix(1);
  if (t.empty()) return std::nullopt;
  long long i = 0;
  auto r = std::from_chars(t.data(), t.data() + t.size(), i);
  if (r.ec == std::errc() && r.ptr == t.data() + t.size()) return i;
  // Accept whole numbers written in floating-point form, e.g. "1e6" steps.
  double d = 0.0;
  auto rd = std::from_chars(t.data(), t.data() + t.size(), d);
  if (rd.ec != std::errc() || rd.ptr != t.data() + t.size()) return std::nullopt;
  if (!std::isfinite(d) || std::floor(d) != d || std::fabs(d) > 9007199254740992.0) return std::nullopt;
  return static_cast<long long>(d);
}

std::string wrong_type(const std::string& label, const Site& site, const std::string& expected,
                       const YAML::Node& v) {
  return fmt::format("wrong type for '{}' in {}: expected {}, got {}", label, site.ctx, expected, got_phrase(v));
}

// Converts one value (never null unless the kind is Node); errors at the value.
Parsed convert(const ParamSpec& spec, const YAML::Node& v, const Site& site) {
  Parsed p;
  const Location loc = location_of(v, site.file);
  const std::string& label = spec.name;
  switch (spec.kind) {
    case Kind::Quantity:
      p.q = read_quantity(spec, v, label, site, loc);
      break;
    case Kind::Integer: {
      if (!v.IsScalar()) throw ConfigError(loc, wrong_type(label, site, describe(spec), v));
      const auto i = parse_integer(v.Scalar());
      if (!i)
        throw ConfigError(loc, fmt::format("invalid value for '{}' in {}: expected an integer, got \"{}\"", label,
                                           site.ctx, v.Scalar()));
      check_bounds(spec, static_cast<double>(*i), v.Scalar(), label, site, loc);
      p.i = *i;
      break;
    }
    case Kind::String:
      if (!v.IsScalar()) throw ConfigError(loc, wrong_type(label, site, describe(spec), v));
      p.s = v.Scalar();
      break;
    case Kind::Bool:
      if (!v.IsScalar()) throw ConfigError(loc, wrong_type(label, site, describe(spec), v));
      if (!YAML::convert<bool>::decode(v, p.b))
        throw ConfigError(loc, fmt::format("invalid value for '{}' in {}: expected true or false, got \"{}\"",
                                           label, site.ctx, v.Scalar()));
      break;
    case Kind::Choice: {
      if (!v.IsScalar()) throw ConfigError(loc, wrong_type(label, site, describe(spec), v));
      const std::string& s = v.Scalar();
      if (std::find(spec.choices.begin(), spec.choices.end(), s) == spec.choices.end()) {
        const auto hint = closest(s, spec.choices);
        throw ConfigError(loc, fmt::format("invalid value '{}' for '{}' in {}; {}expected one of: {}", s, label,
                                           site.ctx, hint ? fmt::format("did you mean '{}'? ", *hint) : "",
                                           join(spec.choices)));
      }
      p.s = s;
      break;
    }
    case Kind::QuantityList:
    case Kind::Vector3: {
      if (!v.IsSequence()) throw ConfigError(loc, wrong_type(label, site, describe(spec), v));
      if (spec.kind == Kind::Vector3 && v.size() != 3)
        throw ConfigError(loc, fmt::format("wrong number of values for '{}' in {}: expected 3 values [x, y, z], got {}",
                                           label, site.ctx, v.size()));
      for (std::size_t k = 0; k < v.size(); ++k) {
        const YAML::Node item = v[k];
        // A null item's mark points at the next token, so name the list instead.
        const Location item_loc = item.IsNull() ? loc : location_of(item, site.file);
        p.list.push_back(read_quantity(spec, item, fmt::format("{}[{}]", label, k), site, item_loc));
      }
      break;
    }
    case Kind::Node:
      break;
  }
  return p;
}

}  // namespace

const YAML::Node& yaml_of(const Params& p, const std::string& name) {
  const Params::Value* v = ParamsAccess::find(p, name);
  if (!v) detail::check_access(nullptr, false, false, name, p.context(), {}, "yaml_of");
  return v->raw;
}

YAML::Node resolved(const Params& p) {
  const auto& specs_ = ParamsAccess::specs(p);
  const auto& values_ = ParamsAccess::values(p);
  using Value = Params::Value;
  YAML::Node out(YAML::NodeType::Map);
  // Pass-through keys (e.g. a plugin's "type") first, as the reader expects them.
  for (std::size_t k = specs_.size(); k < values_.size(); ++k)
    if (values_[k]->present) out[values_[k]->name] = YAML::Clone(values_[k]->raw);
  for (std::size_t k = 0; k < specs_.size(); ++k) {
    const ParamSpec& spec = specs_[k];
    const Value& v = *values_[k];
    if (!v.present) {
      out[spec.name] = YAML::Node(YAML::NodeType::Null);
      continue;
    }
    switch (spec.kind) {
      case Kind::Quantity: out[spec.name] = v.data.q; break;
      case Kind::Integer: out[spec.name] = v.data.i; break;
      case Kind::String:
      case Kind::Choice: out[spec.name] = v.data.s; break;
      case Kind::Bool: out[spec.name] = v.data.b; break;
      case Kind::QuantityList:
      case Kind::Vector3: {
        YAML::Node seq(YAML::NodeType::Sequence);
        for (double x : v.data.list) seq.push_back(x);
        seq.SetStyle(YAML::EmitterStyle::Flow);
        out[spec.name] = seq;
        break;
      }
      case Kind::Node: out[spec.name] = YAML::Clone(v.raw); break;
    }
  }
  return out;
}

Params validate(const YAML::Node& map, const std::vector<ParamSpec>& spec, const std::string& file,
                const std::string& context, const std::vector<std::string>& ignore) {
  Params p = ParamsAccess::make(spec, context, location_of(map, file));
  auto& values = ParamsAccess::values(p);
  const Location& map_where = p.map_location();
  const std::string ctx = context.empty() ? "the configuration" : context;
  const Site site{file, ctx};

  // Broken declarations are the plugin author's bug; say so before touching the file.
  for (std::size_t k = 0; k < spec.size(); ++k) {
    const ParamSpec& s = spec[k];
    for (std::size_t j = 0; j < k; ++j)
      if (spec[j].name == s.name)
        throw std::logic_error(fmt::format("parameter '{}' is declared twice for {}", s.name, ctx));
    if (s.kind == Kind::Choice && s.choices.empty())
      throw std::logic_error(fmt::format("choice parameter '{}' of {} declares no choices", s.name, ctx));
    if (detail::has_unit(s.kind)) {
      try {
        parse_unit(s.unit);
      } catch (const std::invalid_argument& e) {
        throw std::logic_error(fmt::format("parameter '{}' of {} declares a bad unit: {}", s.name, ctx, e.what()));
      }
    }
  }

  std::vector<std::string> allowed;
  for (const auto& s : spec) allowed.push_back(s.name);
  for (const auto& i : ignore) allowed.push_back(i);

  for (const auto& s : spec) {
    auto v = std::make_shared<Params::Value>();
    v->name = s.name;
    values.push_back(std::move(v));
  }
  for (const auto& i : ignore) {
    if (detail::spec_named(spec, i)) continue;
    auto v = std::make_shared<Params::Value>();
    v->name = i;
    v->extra = true;
    values.push_back(std::move(v));
  }

  // An empty block (`material:` with nothing under it) is an empty map.
  const bool empty = !map.IsDefined() || map.IsNull();
  if (!empty && !map.IsMap()) {
    const std::string keys = allowed.empty() ? "no keys" : "keys: " + join(allowed);
    throw ConfigError(map_where,
                      fmt::format("expected a map of {} settings ({}), got {}", ctx, keys, got_phrase(map)));
  }

  std::vector<std::pair<std::string, Location>> seen;
  if (!empty) {
    for (const auto& kv : map) {
      const YAML::Node& key = kv.first;
      const YAML::Node& val = kv.second;
      const Location key_loc = location_of(key, file);
      if (!key.IsScalar())
        throw ConfigError(key_loc, fmt::format("expected a key name in {}, got {}", ctx, got_phrase(key)));
      const std::string name = key.Scalar();
      // yaml-cpp keeps duplicate keys silently; a second value would be ignored.
      for (const auto& [prev, prev_loc] : seen)
        if (prev == name)
          throw ConfigError(key_loc, fmt::format("duplicate key '{}' in {} (first given at line {}, column {})", name,
                                                 ctx, prev_loc.line, prev_loc.column));
      seen.emplace_back(name, key_loc);

      std::size_t idx = 0;
      while (idx < values.size() && values[idx]->name != name) ++idx;
      if (idx == values.size()) {
        if (allowed.empty())
          throw ConfigError(key_loc, fmt::format("unknown key '{}' in {}, which takes no keys", name, ctx));
        const auto hint = closest(name, allowed);
        throw ConfigError(key_loc, fmt::format("unknown key '{}' in {}; {}expected one of: {}", name, ctx,
                                               hint ? fmt::format("did you mean '{}'? ", *hint) : "", join(allowed)));
      }
      Params::Value& v = *values[idx];
      v.given = true;
      v.present = true;
      v.raw = val;
      // An empty value's mark points at the next token; the key is where the user looks.
      v.loc = val.IsNull() ? key_loc : location_of(val, file);
      if (v.extra) continue;
      const ParamSpec& s = spec[idx];
      if (s.kind == Kind::Node) continue;
      if (val.IsNull())
        throw ConfigError(key_loc,
                          fmt::format("missing value for '{}' in {}; expected {}", name, ctx, describe(s)));
      v.data = convert(s, val, site);
    }
  }

  for (std::size_t k = 0; k < spec.size(); ++k) {
    const ParamSpec& s = spec[k];
    Params::Value& v = *values[k];
    if (v.given) continue;
    if (!s.default_value) {
      const std::string meaning = s.meaning.empty() ? "" : fmt::format(" (meaning: {})", s.meaning);
      throw ConfigError(map_where, fmt::format("missing required key '{}' in {}{}; expected {}", s.name, ctx,
                                              meaning, describe(s)));
    }
    YAML::Node d;
    try {
      d = YAML::Load(*s.default_value);
    } catch (const YAML::Exception& e) {
      throw std::logic_error(
          fmt::format("the default of '{}' in {} is not valid YAML: {}", s.name, ctx, e.msg));
    }
    v.raw = d;
    v.loc = map_where;
    if (d.IsNull()) continue;  // optional with no default value: has() is false
    const std::string default_file = "<default>";
    try {
      v.data = convert(s, d, Site{default_file, ctx});
    } catch (const ConfigError& e) {
      throw std::logic_error(fmt::format("the default \"{}\" of '{}' in {} is invalid: {}", *s.default_value,
                                         s.name, ctx, e.message()));
    }
    v.present = true;
  }
  return p;
}

// ---- Files ------------------------------------------------------------------

YAML::Node load_file(const std::string& path) {
  const Location nowhere{path, 0, 0};
  std::error_code ec;
  if (std::filesystem::is_directory(path, ec)) throw ConfigError(nowhere, "cannot open file: it is a directory");
  errno = 0;
  std::ifstream in(path, std::ios::binary);
  if (!in) {
    const int err = errno;
    throw ConfigError(nowhere, err ? fmt::format("cannot open file ({})", std::strerror(err)) : "cannot open file");
  }
  try {
    return YAML::Load(in);
  } catch (const YAML::Exception& e) {
    Location loc = nowhere;
    if (!e.mark.is_null()) {
      loc.line = e.mark.line + 1;
      loc.column = e.mark.column + 1;
    }
    throw ConfigError(loc, "YAML syntax error: " + e.msg);
  }
}

}  // namespace frmdem::config
