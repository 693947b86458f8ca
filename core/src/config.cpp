// Configuration: units and quantities (a small recursive-descent parser for
// unit expressions such as "kg/m^3", "N*m", "J/(kg K)"), parameter
// declarations, validation with file:line:column errors, and file loading.
// Everything is converted to SI.
#include <frmdem/config.hpp>

#include <fmt/format.h>

#include <algorithm>
#include <array>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <charconv>
#include <cmath>
#include <numbers>
#include <string_view>

namespace frmdem::config {

namespace {

Dimension operator+(Dimension a, const Dimension& b) {
  a.kg += b.kg;
  a.m += b.m;
  a.s += b.s;
  a.K += b.K;
  a.A += b.A;
  return a;
}

Dimension scaled(Dimension d, int e) {
  d.kg *= e;
  d.m *= e;
  d.s *= e;
  d.K *= e;
  d.A *= e;
  return d;
}

Unit multiply(const Unit& a, const Unit& b) { return {a.factor * b.factor, a.dim + b.dim}; }
Unit power(const Unit& u, int e) { return {std::pow(u.factor, e), scaled(u.dim, e)}; }

constexpr Dimension kLength{0, 1, 0, 0, 0};
constexpr Dimension kMass{1, 0, 0, 0, 0};
constexpr Dimension kTime{0, 0, 1, 0, 0};
constexpr Dimension kTemperature{0, 0, 0, 1, 0};
constexpr Dimension kCurrent{0, 0, 0, 0, 1};
constexpr Dimension kForce{1, 1, -2, 0, 0};
constexpr Dimension kPressure{1, -1, -2, 0, 0};
constexpr Dimension kEnergy{1, 2, -2, 0, 0};
constexpr Dimension kPower{1, 2, -3, 0, 0};
constexpr Dimension kRate{0, 0, -1, 0, 0};

struct NamedUnit {
  std::string_view symbol;
  double factor;
  Dimension dim;
  bool prefixable;
};

// "kg" is listed on its own so "kkg" is not accepted; "g" carries the prefixes.
const std::array<NamedUnit, 17> kUnits{{
    {"m", 1.0, kLength, true},
    {"g", 1e-3, kMass, true},
    {"kg", 1.0, kMass, false},
    {"s", 1.0, kTime, true},
    {"min", 60.0, kTime, false},
    {"h", 3600.0, kTime, false},
    {"K", 1.0, kTemperature, true},
    {"A", 1.0, kCurrent, true},
    {"N", 1.0, kForce, true},
    {"Pa", 1.0, kPressure, true},
    {"bar", 1e5, kPressure, true},
    {"J", 1.0, kEnergy, true},
    {"W", 1.0, kPower, true},
    {"Hz", 1.0, kRate, true},
    {"rad", 1.0, {}, true},
    {"deg", std::numbers::pi / 180.0, {}, false},
    {"\xC2\xB0", std::numbers::pi / 180.0, {}, false},  // degree sign
}};

struct Prefix {
  std::string_view symbol;
  double factor;
};

// Longest symbols first so "da" wins over "d".
const std::array<Prefix, 15> kPrefixes{{
    {"da", 1e1},
    {"\xC2\xB5", 1e-6},  // micro sign
    {"\xCE\xBC", 1e-6},  // Greek small mu
    {"T", 1e12},
    {"G", 1e9},
    {"M", 1e6},
    {"k", 1e3},
    {"h", 1e2},
    {"d", 1e-1},
    {"c", 1e-2},
    {"m", 1e-3},
    {"u", 1e-6},
    {"n", 1e-9},
    {"p", 1e-12},
    {"f", 1e-15},
}};

constexpr const char* kKnownUnits =
    "known units: m, g, s, K, A, N, Pa, bar, J, W, Hz, rad (each with an SI prefix such as "
    "k, M, G, c, m, u), kg, min, h, deg, %";

std::optional<Unit> lookup_symbol(std::string_view name) {
  for (const auto& u : kUnits)
    if (u.symbol == name) return Unit{u.factor, u.dim};
  for (const auto& p : kPrefixes) {
    if (name.size() <= p.symbol.size() || name.substr(0, p.symbol.size()) != p.symbol) continue;
    const auto rest = name.substr(p.symbol.size());
    for (const auto& u : kUnits)
      if (u.prefixable && u.symbol == rest) return Unit{p.factor * u.factor, u.dim};
  }
  return std::nullopt;
}

// Grammar:  expr := factor { ('*' | '.' | ' ' | '/') factor }
//           factor := primary [ '^' integer ]
//           primary := symbol | '1' | '(' expr ')'
// A '/' divides by the next factor only, so "W/m/K" is W m^-1 K^-1.
class UnitParser {
 public:
  explicit UnitParser(std::string_view text) : text_(text) {}

  Unit parse() {
    skip_space();
    if (at_end()) return {};
    Unit u = expr();
    if (!at_end()) error(fmt::format("unexpected '{}'", text_[pos_]));
    return u;
  }

 private:
  std::string_view text_;
  std::size_t pos_ = 0;

  bool at_end() const { return pos_ >= text_.size(); }

  bool skip_space() {
    const std::size_t start = pos_;
    while (!at_end() && (text_[pos_] == ' ' || text_[pos_] == '\t')) ++pos_;
    return pos_ != start;
  }

  [[noreturn]] void error(const std::string& what) const {
    throw std::invalid_argument(fmt::format("invalid unit \"{}\": {}", text_, what));
  }

  Unit expr() {
    Unit result;
    skip_space();
    if (!at_end() && text_[pos_] == '/') {
      // "/s" reads as "1/s".
    } else {
      result = factor();
    }
    while (true) {
      const bool spaced = skip_space();
      if (at_end() || text_[pos_] == ')') break;
      const char c = text_[pos_];
      if (c == '*' || c == '.') {
        ++pos_;
        result = multiply(result, factor());
      } else if (c == '/') {
        ++pos_;
        result = multiply(result, power(factor(), -1));
      } else if (spaced) {
        result = multiply(result, factor());
      } else {
        error(fmt::format("unexpected '{}'", c));
      }
    }
    return result;
  }

  Unit factor() {
    Unit base = primary();
    const std::size_t after = pos_;
    skip_space();
    if (at_end() || text_[pos_] != '^') {
      pos_ = after;  // leave the space: it may be an implicit product
    } else {
      ++pos_;
      skip_space();
      const std::size_t start = pos_;
      if (!at_end() && (text_[pos_] == '-' || text_[pos_] == '+')) ++pos_;
      while (!at_end() && std::isdigit(static_cast<unsigned char>(text_[pos_]))) ++pos_;
      int e = 0;
      const char* first = text_.data() + start;
      if (*first == '+') ++first;
      const auto [ptr, ec] = std::from_chars(first, text_.data() + pos_, e);
      if (ec != std::errc() || ptr != text_.data() + pos_) error("expected an integer exponent after '^'");
      base = power(base, e);
    }
    return base;
  }

  static bool is_symbol_byte(unsigned char c) { return std::isalpha(c) || c >= 0x80; }

  Unit primary() {
    skip_space();
    if (at_end()) error("a unit is missing at the end");
    const char c = text_[pos_];
    if (c == '(') {
      ++pos_;
      Unit inner = expr();
      if (at_end() || text_[pos_] != ')') error("missing ')'");
      ++pos_;
      return inner;
    }
    if (c == '%') {
      ++pos_;
      return {0.01, {}};
    }
    if (std::isdigit(static_cast<unsigned char>(c))) {
      const std::size_t start = pos_;
      while (!at_end() && std::isdigit(static_cast<unsigned char>(text_[pos_]))) ++pos_;
      if (text_.substr(start, pos_ - start) != "1")
        error("the only number allowed inside a unit is 1, as in \"1/s\"");
      return {};
    }
    if (!is_symbol_byte(static_cast<unsigned char>(c))) error(fmt::format("unexpected '{}'", c));
    const std::size_t start = pos_;
    while (!at_end() && is_symbol_byte(static_cast<unsigned char>(text_[pos_]))) ++pos_;
    const auto name = text_.substr(start, pos_ - start);
    if (auto u = lookup_symbol(name)) return *u;
    throw std::invalid_argument(fmt::format("unknown unit '{}' ({})", name, kKnownUnits));
  }
};

struct DimensionInfo {
  Dimension dim;
  const char* name;
  const char* example;  // a typical value with a unit, for messages
};

const std::array<DimensionInfo, 17> kDimensionNames{{
    {{}, "dimensionless number", "0.5"},
    {kLength, "length", "1 mm"},
    {{0, 2, 0, 0, 0}, "area", "1 mm^2"},
    {{0, 3, 0, 0, 0}, "volume", "1 mm^3"},
    {kMass, "mass", "1 g"},
    {kTime, "time", "1 ms"},
    {kTemperature, "temperature", "293 K"},
    {kPressure, "pressure/stress", "100 kPa"},
    {{1, -3, 0, 0, 0}, "density", "2650 kg/m^3"},
    {{0, 1, -1, 0, 0}, "velocity", "0.01 m/s"},
    {{0, 1, -2, 0, 0}, "acceleration", "9.81 m/s^2"},
    {kForce, "force", "10 N"},
    {kRate, "strain rate/frequency", "0.01 1/s"},
    {kEnergy, "energy", "1 J"},
    {kPower, "power", "1 W"},
    {{1, 0, -2, 0, 0}, "stiffness (force per length)", "1e6 N/m"},
    {{1, -1, -1, 0, 0}, "dynamic viscosity", "1 Pa*s"},
}};

const DimensionInfo* info_of(const Dimension& d) {
  for (const auto& i : kDimensionNames)
    if (i.dim == d) return &i;
  return nullptr;
}

std::string_view trim(std::string_view s) {
  const auto b = s.find_first_not_of(" \t\r\n");
  if (b == std::string_view::npos) return {};
  const auto e = s.find_last_not_of(" \t\r\n");
  return s.substr(b, e - b + 1);
}

}  // namespace

std::string Dimension::str() const {
  std::string out;
  const auto add = [&](const char* sym, int e) {
    if (e == 0) return;
    if (!out.empty()) out += ' ';
    out += sym;
    if (e != 1) out += fmt::format("^{}", e);
  };
  add("kg", kg);
  add("m", m);
  add("s", s);
  add("K", K);
  add("A", A);
  return out.empty() ? "1" : out;
}

Unit parse_unit(const std::string& expr) { return UnitParser(trim(expr)).parse(); }

namespace {

std::string article(const std::string& noun) {
  if (noun.empty()) return noun;
  const char c = noun.front();
  const bool vowel = c == 'a' || c == 'e' || c == 'i' || c == 'o' || c == 'u';
  return (vowel ? "an " : "a ") + noun;
}

std::string format_number(double v) { return fmt::format("{}", v); }

bool is_angle_unit(const std::string& unit) {
  const auto u = trim(unit);
  return u == "rad" || u == "deg" || u == "\xC2\xB0";
}

std::string dimension_phrase(const Dimension& d) {
  if (const auto* i = info_of(d)) return i->name;
  return {};
}

std::string expectation(const std::string& unit) {
  const auto u = std::string(trim(unit));
  if (is_angle_unit(u)) return "an angle (bare numbers are radians), e.g. \"30 deg\"";
  const Unit parsed = parse_unit(u);
  if (parsed.dim == Dimension{}) {
    if (u == "%") return "a fraction, e.g. \"30 %\" or 0.3";
    return "a dimensionless number";
  }
  const auto* i = info_of(parsed.dim);
  const std::string dim = parsed.dim.str();
  if (i == nullptr) {
    const std::string shown = dim == u ? u : fmt::format("{} ({})", u, dim);
    return fmt::format("a quantity in {}, e.g. \"1 {}\"", shown, u);
  }
  return fmt::format("{} in {}, e.g. \"{}\"", article(i->name), u, i->example);
}

}  // namespace

double parse_quantity(const std::string& text, const std::string& unit) {
  const Unit expected = parse_unit(unit);
  const std::string_view body = trim(text);

  // Names the expected dimension, e.g. "a pressure/stress in Pa (kg m^-1 s^-2)".
  const auto expected_phrase = [&]() -> std::string {
    if (expected.dim == Dimension{}) return "a dimensionless number";
    const std::string dim = expected.dim.str();
    const std::string name = dimension_phrase(expected.dim);
    const std::string noun = name.empty() ? "a quantity" : article(name);
    const std::string u(trim(unit));
    return u == dim ? fmt::format("{} in {}", noun, u) : fmt::format("{} in {} ({})", noun, u, dim);
  };

  std::string_view num = body;
  if (!num.empty() && num.front() == '+') num.remove_prefix(1);
  double value = 0.0;
  const auto [ptr, ec] = std::from_chars(num.data(), num.data() + num.size(), value);
  if (ec == std::errc::result_out_of_range)
    throw std::invalid_argument(fmt::format("the number in \"{}\" is out of range", body));
  if (ec != std::errc() || num.empty()) {
    throw std::invalid_argument(fmt::format("expected a number, optionally with a unit ({}), got \"{}\"",
                                            expectation(unit), body));
  }
  if (!std::isfinite(value))
    throw std::invalid_argument(fmt::format("expected a finite number, got \"{}\"", body));

  const std::string_view unit_text = trim(std::string_view(ptr, num.data() + num.size() - ptr));
  if (unit_text.empty()) return value;  // bare numbers are SI

  Unit given;
  try {
    given = parse_unit(std::string(unit_text));
  } catch (const std::invalid_argument& e) {
    throw std::invalid_argument(
        fmt::format("in \"{}\": {}; expected {}", body, e.what(), expectation(unit)));
  }
  if (!(given.dim == expected.dim)) {
    const std::string gname = dimension_phrase(given.dim);
    const std::string gdim = given.dim.str();
    const std::string gdesc = gname.empty() ? gdim : fmt::format("{}, {}", gname, gdim);
    throw std::invalid_argument(fmt::format("expected {}, got \"{}\" ({})", expected_phrase(), body, gdesc));
  }
  return value * given.factor;
}

// ---- Locations and errors ------------------------------------------------

std::string Location::str() const {
  const std::string f = file.empty() ? "<config>" : file;
  // Without a position (e.g. a file that cannot be opened) only the file is named.
  if (line <= 0) return f;
  return fmt::format("{}:{}:{}", f, line, column);
}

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

ConfigError::~ConfigError() = default;

ConfigError::ConfigError(const Location& where, const std::string& message)
    : std::runtime_error(where.str() + ": " + message), where_(where), message_(message) {}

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

bool has_unit(Kind k) { return k == Kind::Quantity || k == Kind::QuantityList || k == Kind::Vector3; }

std::string join(const std::vector<std::string>& items) {
  std::string out;
  for (const auto& i : items) {
    if (!out.empty()) out += ", ";
    out += i;
  }
  return out;
}

std::string lower(std::string s) {
  for (auto& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// Optimal string alignment distance (Levenshtein plus adjacent transpositions).
std::size_t edit_distance(const std::string& a, const std::string& b) {
  std::vector<std::vector<std::size_t>> d(a.size() + 1, std::vector<std::size_t>(b.size() + 1));
  for (std::size_t i = 0; i <= a.size(); ++i) d[i][0] = i;
  for (std::size_t j = 0; j <= b.size(); ++j) d[0][j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    for (std::size_t j = 1; j <= b.size(); ++j) {
      const std::size_t cost = a[i - 1] == b[j - 1] ? 0 : 1;
      d[i][j] = std::min({d[i - 1][j] + 1, d[i][j - 1] + 1, d[i - 1][j - 1] + cost});
      if (i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1])
        d[i][j] = std::min(d[i][j], d[i - 2][j - 2] + 1);
    }
  }
  return d[a.size()][b.size()];
}

// The closest option when it is plausibly a typo of `word`.
std::optional<std::string> closest(const std::string& word, const std::vector<std::string>& options) {
  std::optional<std::string> best;
  std::size_t best_d = 0;
  const std::string w = lower(word);
  for (const auto& o : options) {
    const std::size_t d = edit_distance(w, lower(o));
    const std::size_t limit = std::max<std::size_t>(1, std::max(w.size(), o.size()) / 3);
    if (d > limit || d >= o.size()) continue;
    if (!best || d < best_d) {
      best = o;
      best_d = d;
    }
  }
  return best;
}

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

std::string bound_text(double si, const ParamSpec& spec) {
  if (!has_unit(spec.kind) || spec.unit.empty()) return format_number(si);
  const Unit u = parse_unit(spec.unit);
  return fmt::format("{} {}", format_number(si / u.factor), spec.unit);
}

std::string bounds_phrase(const ParamSpec& spec) {
  if (spec.min && spec.max) return fmt::format(", between {} and {}", bound_text(*spec.min, spec), bound_text(*spec.max, spec));
  if (spec.min) return fmt::format(", at least {}", bound_text(*spec.min, spec));
  if (spec.max) return fmt::format(", at most {}", bound_text(*spec.max, spec));
  return {};
}

// Parsed value of one parameter; which member is used depends on the kind.
struct Parsed {
  double q = 0.0;
  long long i = 0;
  bool b = false;
  std::string s;
  std::vector<double> list;
};

// What every conversion needs to word its errors.
struct Site {
  const std::string& file;
  const std::string& ctx;
};

void check_bounds(const ParamSpec& spec, double x, const std::string& text, const std::string& label,
                  const Site& site, const Location& loc) {
  if (spec.min && x < *spec.min)
    throw ConfigError(loc, fmt::format("'{}' in {} must be at least {}, got {}", label, site.ctx,
                                       bound_text(*spec.min, spec), shown_text(text)));
  if (spec.max && x > *spec.max)
    throw ConfigError(loc, fmt::format("'{}' in {} must be at most {}, got {}", label, site.ctx,
                                       bound_text(*spec.max, spec), shown_text(text)));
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

}  // namespace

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

struct Params::Value {
  std::string name;
  bool given = false;    // written in the file
  bool present = false;  // given or defaulted
  bool extra = false;    // a key from `ignore`: passed through untouched
  YAML::Node raw;        // as written, or the parsed default
  Location loc;          // of the value (of the key when the value is empty)
  Parsed data;
};

const Params::Value* Params::find(const std::string& name) const {
  for (const auto& v : values_)
    if (v->name == name) return v.get();
  return nullptr;
}

bool Params::has(const std::string& name) const {
  const Value* v = find(name);
  if (!v) check_access(nullptr, false, false, name, context_, {}, "has");
  return v->present;
}

bool Params::given(const std::string& name) const {
  const Value* v = find(name);
  if (!v) check_access(nullptr, false, false, name, context_, {}, "given");
  return v->given;
}

double Params::quantity(const std::string& name) const {
  const Value* v = find(name);
  check_access(spec_named(specs_, name), v && v->extra, v && v->present, name, context_, {Kind::Quantity}, "quantity");
  return v->data.q;
}

long long Params::integer(const std::string& name) const {
  const Value* v = find(name);
  check_access(spec_named(specs_, name), v && v->extra, v && v->present, name, context_, {Kind::Integer}, "integer");
  return v->data.i;
}

const std::string& Params::string(const std::string& name) const {
  const Value* v = find(name);
  check_access(spec_named(specs_, name), v && v->extra, v && v->present, name, context_,
               {Kind::String, Kind::Choice}, "string");
  return v->data.s;
}

bool Params::boolean(const std::string& name) const {
  const Value* v = find(name);
  check_access(spec_named(specs_, name), v && v->extra, v && v->present, name, context_, {Kind::Bool}, "boolean");
  return v->data.b;
}

std::vector<double> Params::quantities(const std::string& name) const {
  const Value* v = find(name);
  check_access(spec_named(specs_, name), v && v->extra, v && v->present, name, context_,
               {Kind::QuantityList, Kind::Vector3}, "quantities");
  return v->data.list;
}

const YAML::Node& Params::node(const std::string& name) const {
  const Value* v = find(name);
  if (!v) check_access(nullptr, false, false, name, context_, {}, "node");
  return v->raw;
}

Location Params::where(const std::string& name) const {
  const Value* v = find(name);
  if (!v) check_access(nullptr, false, false, name, context_, {}, "where");
  return v->given ? v->loc : where_;
}

void Params::fail(const std::string& name, const std::string& message) const {
  throw ConfigError(where(name), message);
}

YAML::Node Params::resolved() const {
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
  Params p;
  p.specs_ = spec;
  p.context_ = context;
  p.where_ = location_of(map, file);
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
    if (has_unit(s.kind)) {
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
    p.values_.push_back(std::move(v));
  }
  for (const auto& i : ignore) {
    if (spec_named(spec, i)) continue;
    auto v = std::make_shared<Params::Value>();
    v->name = i;
    v->extra = true;
    p.values_.push_back(std::move(v));
  }

  // An empty block (`material:` with nothing under it) is an empty map.
  const bool empty = !map.IsDefined() || map.IsNull();
  if (!empty && !map.IsMap()) {
    const std::string keys = allowed.empty() ? "no keys" : "keys: " + join(allowed);
    throw ConfigError(p.where_,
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
      while (idx < p.values_.size() && p.values_[idx]->name != name) ++idx;
      if (idx == p.values_.size()) {
        if (allowed.empty())
          throw ConfigError(key_loc, fmt::format("unknown key '{}' in {}, which takes no keys", name, ctx));
        const auto hint = closest(name, allowed);
        throw ConfigError(key_loc, fmt::format("unknown key '{}' in {}; {}expected one of: {}", name, ctx,
                                               hint ? fmt::format("did you mean '{}'? ", *hint) : "", join(allowed)));
      }
      Params::Value& v = *p.values_[idx];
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
    Params::Value& v = *p.values_[k];
    if (v.given) continue;
    if (!s.default_value) {
      const std::string meaning = s.meaning.empty() ? "" : fmt::format(" (meaning: {})", s.meaning);
      throw ConfigError(p.where_, fmt::format("missing required key '{}' in {}{}; expected {}", s.name, ctx,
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
    v.loc = p.where_;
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
