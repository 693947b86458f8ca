// Units and quantities: conversion to SI and the wording of unit errors.
#include <frmdem/config/units.hpp>
#include <frmdem/config/yaml.hpp>

#include <gtest/gtest.h>

#include <cmath>
#include <numbers>
#include <string>

namespace cfg = frmdem::config;

namespace {

// The message of the std::invalid_argument thrown by parse_quantity.
std::string quantity_error(const std::string& text, const std::string& unit) {
  try {
    cfg::parse_quantity(text, unit);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(no error)";
}

std::string unit_error(const std::string& expr) {
  try {
    cfg::parse_unit(expr);
  } catch (const std::invalid_argument& e) {
    return e.what();
  }
  return "(no error)";
}

}  // namespace

TEST(Units, PressurePrefixesScaleToPascal) {
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("500 MPa", "Pa"), 5e8);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("100 kPa", "Pa"), 1e5);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("70 GPa", "Pa"), 7e10);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("3 Pa", "Pa"), 3.0);
}

TEST(Units, LengthPrefixesScaleToMetre) {
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("1 mm", "m"), 1e-3);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("1mm", "m"), 1e-3);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("250 um", "m"), 2.5e-4);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("250 \xC2\xB5m", "m"), 2.5e-4);  // micro sign
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("250 \xCE\xBCm", "m"), 2.5e-4);  // Greek mu
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("2.5 cm", "m"), 0.025);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("1.2 km", "m"), 1200.0);
}

TEST(Units, TimeMassAndForcePrefixes) {
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("2 ms", "s"), 2e-3);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("5 us", "s"), 5e-6);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("3 kg", "kg"), 3.0);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("3 g", "kg"), 3e-3);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("2 kN", "N"), 2000.0);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("4 mN", "N"), 4e-3);
}

TEST(Units, CompoundUnitsConvertToSi) {
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("2790 kg/m^3", "kg/m^3"), 2790.0);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("2.79 g/cm^3", "kg/m^3"), 2790.0);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("9.81 m/s^2", "m/s^2"), 9.81);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("10 mm/s", "m/s"), 0.01);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("0.5 1/s", "1/s"), 0.5);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("0.5 s^-1", "1/s"), 0.5);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("20 Hz", "1/s"), 20.0);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("3 N*m", "J"), 3.0);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("3 N.m", "J"), 3.0);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("2 kN/m", "N/m"), 2000.0);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("1 mPa*s", "Pa*s"), 1e-3);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("7 W", "J/s"), 7.0);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("1e6 m^-3", "1/m^3"), 1e6);
}

TEST(Units, AnglesAndPercentAreDimensionless) {
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("180 deg", "rad"), std::numbers::pi);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("30 deg", ""), std::numbers::pi / 6.0);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("0.5 rad", "rad"), 0.5);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("30 %", ""), 0.3);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("30%", "1"), 0.3);
}

TEST(Units, BareNumbersAreTakenAsSi) {
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("5e8", "Pa"), 5e8);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("  -0.25 ", "m/s"), -0.25);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("+3", ""), 3.0);
  EXPECT_DOUBLE_EQ(cfg::parse_quantity("2", "mm"), 2.0);
}

TEST(Units, ParseUnitGivesFactorAndDimension) {
  const cfg::Unit density = cfg::parse_unit("g/cm^3");
  EXPECT_DOUBLE_EQ(density.factor, 1000.0);
  EXPECT_EQ(density.dim, (cfg::Dimension{1, -3, 0, 0, 0}));

  const cfg::Unit conductivity = cfg::parse_unit("W/(m K)");
  EXPECT_DOUBLE_EQ(conductivity.factor, 1.0);
  EXPECT_EQ(conductivity.dim, (cfg::Dimension{1, 1, -3, -1, 0}));

  const cfg::Unit chained = cfg::parse_unit("W/m/K");
  EXPECT_EQ(chained.dim, conductivity.dim);

  const cfg::Unit mpa = cfg::parse_unit("MPa");
  EXPECT_DOUBLE_EQ(mpa.factor, 1e6);
  EXPECT_EQ(mpa.dim, (cfg::Dimension{1, -1, -2, 0, 0}));

  const cfg::Unit minutes = cfg::parse_unit("min");
  EXPECT_DOUBLE_EQ(minutes.factor, 60.0);
  EXPECT_EQ(minutes.dim, (cfg::Dimension{0, 0, 1, 0, 0}));

  EXPECT_EQ(cfg::parse_unit("").dim, cfg::Dimension{});
  EXPECT_EQ(cfg::parse_unit("1").dim, cfg::Dimension{});
  EXPECT_DOUBLE_EQ(cfg::parse_unit("mm^3").factor, 1e-9);
}

TEST(Units, DimensionStrListsExponentsInKgMSOrder) {
  EXPECT_EQ((cfg::Dimension{1, -3, 0, 0, 0}).str(), "kg m^-3");
  EXPECT_EQ((cfg::Dimension{1, -1, -2, 0, 0}).str(), "kg m^-1 s^-2");
  EXPECT_EQ((cfg::Dimension{0, 1, 0, 0, 0}).str(), "m");
  EXPECT_EQ(cfg::Dimension{}.str(), "1");
  // The printed form parses back to the same dimension.
  EXPECT_EQ(cfg::parse_unit("kg m^-1 s^-2").dim, (cfg::Dimension{1, -1, -2, 0, 0}));
}

TEST(Units, WrongDimensionNamesExpectedAndGiven) {
  EXPECT_EQ(quantity_error("1 m", "Pa"),
            "expected a pressure/stress in Pa (kg m^-1 s^-2), got \"1 m\" (length, m)");
  EXPECT_EQ(quantity_error("2 MPa", "kg/m^3"),
            "expected a density in kg/m^3 (kg m^-3), got \"2 MPa\" (pressure/stress, kg m^-1 s^-2)");
  EXPECT_EQ(quantity_error("1 s", "m/s"), "expected a velocity in m/s (m s^-1), got \"1 s\" (time, s)");
  EXPECT_EQ(quantity_error("1 kg", "m"), "expected a length in m, got \"1 kg\" (mass, kg)");
  EXPECT_EQ(quantity_error("3 mm", ""), "expected a dimensionless number, got \"3 mm\" (length, m)");
  EXPECT_EQ(quantity_error("1 N", "m/s^2"),
            "expected an acceleration in m/s^2 (m s^-2), got \"1 N\" (force, kg m s^-2)");
  EXPECT_EQ(quantity_error("1 m^4", "1/s"),
            "expected a strain rate/frequency in 1/s (s^-1), got \"1 m^4\" (m^4)");
}

TEST(Units, UnknownUnitIsNamed) {
  const std::string msg = quantity_error("1 furlong", "m");
  EXPECT_EQ(msg.rfind("in \"1 furlong\": unknown unit 'furlong' (known units: m, g, s,", 0), 0u) << msg;
  EXPECT_NE(msg.find("; expected a length in m, e.g. \"1 mm\""), std::string::npos) << msg;
  EXPECT_EQ(unit_error("kg/parsec").rfind("unknown unit 'parsec'", 0), 0u);
}

TEST(Units, MalformedUnitExpressionsSayWhatIsWrong) {
  EXPECT_EQ(unit_error("m^x"), "invalid unit \"m^x\": expected an integer exponent after '^'");
  EXPECT_EQ(unit_error("kg/"), "invalid unit \"kg/\": a unit is missing at the end");
  EXPECT_EQ(unit_error("(m"), "invalid unit \"(m\": missing ')'");
  EXPECT_EQ(unit_error("2/s"), "invalid unit \"2/s\": the only number allowed inside a unit is 1, as in \"1/s\"");
}

TEST(Units, TextWithoutNumberSaysANumberWasExpected) {
  EXPECT_EQ(quantity_error("abc", "Pa"),
            "expected a number, optionally with a unit (a pressure/stress in Pa, e.g. \"100 kPa\"), got \"abc\"");
  EXPECT_EQ(quantity_error("", ""), "expected a number, optionally with a unit (a dimensionless number), got \"\"");
  EXPECT_EQ(quantity_error("nan", ""), "expected a finite number, got \"nan\"");
}
