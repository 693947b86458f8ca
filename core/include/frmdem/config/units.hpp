// Quantities with units: a unit expression ("MPa", "kg/m^3", "m/s^2",
// "1/s", "N*m", "deg", "%") parsed into a factor to SI and a dimension, and
// numbers with units converted to SI. Everything inside frmdem is SI.
#pragma once
#include <string>

namespace frmdem::config {

// Physical dimension as exponents of kg, m, s, K, A (angles are dimensionless).
struct Dimension {
  int kg = 0, m = 0, s = 0, K = 0, A = 0;
  bool operator==(const Dimension&) const = default;
  std::string str() const;  // e.g. "kg m^-3"
};

struct Unit {
  double factor = 1.0;
  Dimension dim;
};

// Parses a unit expression ("1" or "" for dimensionless) into factor-to-SI
// and dimension. Throws std::invalid_argument with a description on an
// unknown unit.
Unit parse_unit(const std::string& expr);

// Parses a number with an optional unit ("500 MPa", "1mm", "2790 kg/m^3",
// "5e8", "30 %") and converts it to SI for the expected unit `unit`
// (a unit expression as for parse_unit; "" for dimensionless).
// A bare number is taken as already in SI. Throws std::invalid_argument
// saying what was expected on a bad number, unknown unit or wrong dimension.
double parse_quantity(const std::string& text, const std::string& unit);

// What a value of this unit looks like, for messages: "a pressure/stress in
// Pa, e.g. \"100 kPa\"".
std::string expectation(const std::string& unit);

// The shortest text of a number ("0.5", "1e+06").
std::string format_number(double v);

}  // namespace frmdem::config
