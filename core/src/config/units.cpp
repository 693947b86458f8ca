// Units and quantities: a small recursive-descent parser for unit
// expressions such as "kg/m^3", "N*m", "J/(kg K)", and numbers with units
// converted to SI.
#include <frmdem/config/units.hpp>

#include <fmt/format.h>

#include <array>
#include <cctype>
#include <charconv>
#include <cmath>
#include <numbers>
#include <optional>
#include <stdexcept>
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


bool is_angle_unit(const std::string& unit) {
  const auto u = trim(unit);
  return u == "rad" || u == "deg" || u == "\xC2\xB0";
}

std::string dimension_phrase(const Dimension& d) {
  if (const auto* i = info_of(d)) return i->name;
  return {};
}

}  // namespace

std::string format_number(double v) { return fmt::format("{}", v); }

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

}  // namespace frmdem::config
