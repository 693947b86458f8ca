// What every breakage criterion the registry finds must do: share the one
// Weibull strength model (Eq. 8, plugins/criteria/common/weibull.hpp),
// checked statistically for each, and respect the comminution limit and the
// unbreakable flag. Each criterion's own failure surface is tested in its
// folder (plugins/criteria/<name>/test_<name>.cpp).
#include "frmdem_test/criteria.hpp"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <numbers>
#include <string>
#include <tuple>
#include <vector>

using namespace frmdem;
using namespace frmdem::test;

namespace {

std::vector<std::string> criteria() { return registry().names(PluginKind::Criterion); }

// The parameter that sets a criterion's characteristic strength at d_0 (its
// name is the plugin's: sigma_lim_0, sigma_0), found by what it does: given
// 70 MPa without scatter, a grain of diameter d_0 gets a strength of 70 MPa.
// Empty if no parameter does.
std::string characteristic_param(const std::string& name) {
  std::vector<std::string> found;
  for (const auto& s : registry().find(PluginKind::Criterion, name).info.params) {
    if (s.unit != "Pa") continue;
    std::shared_ptr<Criterion> c;
    try {
      c = make_criterion(name, fmt::format("{{{}: 70 MPa, d_0: 2 mm, scatter: none}}", s.name));
    } catch (const std::exception&) {
      continue;  // this one needs others with it (kappa with chi): not the characteristic value
    }
    Particles p;
    add(p, 1, 2e-3);
    c->assign_strength(p, range(0, 1), 1);
    if (p.strength[0] == 70e6) found.push_back(s.name);
  }
  EXPECT_EQ(found.size(), 1u) << name << ": parameters setting the characteristic strength";
  return found.size() == 1 ? found[0] : std::string();
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// Kolmogorov-Smirnov distance of a sample from the Weibull CDF 1 - exp(-(s/sc)^m).
double ks_distance(std::vector<double> s, double sc, double m) {
  std::sort(s.begin(), s.end());
  const double n = static_cast<double>(s.size());
  double d = 0;
  for (std::size_t k = 0; k < s.size(); ++k) {
    const double F = 1 - std::exp(-std::pow(s[k] / sc, m));
    d = std::max({d, (static_cast<double>(k) + 1) / n - F, F - static_cast<double>(k) / n});
  }
  return d;
}

}  // namespace

// ---- Declarations ---------------------------------------------------------

TEST(Criteria, DeclareTheSharedWeibullParametersAndTheirNeeds) {
  ASSERT_FALSE(criteria().empty());
  for (const auto& name : criteria()) {
    SCOPED_TRACE(name);
    const auto& info = registry().find(PluginKind::Criterion, name).info;
    EXPECT_EQ(info.kind, PluginKind::Criterion);
    auto def = [&](const std::string& param) -> std::string {
      for (const auto& s : info.params)
        if (s.name == param) return s.default_value.value_or("<required>");
      return "<missing>";
    };
    EXPECT_EQ(def("weibull_modulus"), "10");
    EXPECT_EQ(def("d_0"), "2 mm");
    EXPECT_EQ(def("d_lim"), "0");
    EXPECT_EQ(def("d_lim_fraction"), "0.25");
    EXPECT_FALSE(characteristic_param(name).empty());
    // What it asks the kernel for is one of the two accumulations, or both.
    const std::uint32_t needs = make_criterion(name, "{}")->needs();
    EXPECT_NE(needs, 0u);
    EXPECT_EQ(needs & ~std::uint32_t{kNeedMaxNormalForce | kNeedParticleStress}, 0u);
  }
}

// The stress-criterion defaults all reach their strength at the same uniaxial
// average stress at d_0 (50 MPa), so swapping criteria keeps the scale:
// within the rounding of the defaults to four digits, without scatter.
TEST(Criteria, StressCriterionDefaultsAgreeInUniaxialCompression) {
  for (const auto& name : criteria()) {
    auto c = make_criterion(name, "{scatter: none}");
    if (!(c->needs() & kNeedParticleStress)) continue;
    SCOPED_TRACE(name);
    Bench r = particles(*c, 2);  // d = d_0
    r.stress[0] = diag(0, 0, 50e6 * (1 - 4e-4));
    r.stress[1] = diag(0, 0, 50e6 * (1 + 4e-4));
    EXPECT_EQ(indices(select(*c, r)), (std::vector<Index>{1}));
  }
}

// ---- The Weibull strength model, for every criterion ----------------------

class WeibullSampling : public ::testing::TestWithParam<std::tuple<std::string, double>> {
 protected:
  std::string name() const { return std::get<0>(GetParam()); }
  double m() const { return std::get<1>(GetParam()); }
  // A sample of its own per case (the plugins share one model, so one seed
  // would give them identical samples).
  std::uint64_t seed() const {
    const auto all = criteria();
    const auto k = std::find(all.begin(), all.end(), name()) - all.begin();
    return 100 * static_cast<std::uint64_t>(k) + static_cast<std::uint64_t>(m());
  }
  std::shared_ptr<Criterion> criterion(double sigma_c) const {
    return make_criterion(name(),
                          fmt::format("{{{}: {} Pa, weibull_modulus: {}}}", characteristic_param(name()), sigma_c, m()));
  }
};

TEST_P(WeibullSampling, KolmogorovSmirnovAndSurvivalAtTheCharacteristicStrength) {
  const double sc = 100e6;
  auto c = criterion(sc);
  const std::size_t n = 10000;
  Bench r = particles(*c, n, 2e-3, seed());  // d = d_0: sigma_c is sigma_0 itself

  const double dn = ks_distance(r.p.strength, sc, m());
  const double crit = 1.628 / std::sqrt(static_cast<double>(n));
  const double survive = static_cast<double>(std::count_if(r.p.strength.begin(), r.p.strength.end(),
                                                           [&](double s) { return s > sc; })) /
                         static_cast<double>(n);
  fmt::print("[ measured ] {} m={}: KS D_n = {:.5f} (1 % critical {:.5f}), survival at sigma_c = {:.4f}\n", name(), m(),
             dn, crit, survive);
  EXPECT_LT(dn, crit);
  EXPECT_NEAR(survive, std::exp(-1.0), 0.015);
  // The same test rejects a 3 % error in sigma_c or a 10 % error in m.
  EXPECT_GT(ks_distance(r.p.strength, 1.03 * sc, m()), crit);
  EXPECT_GT(ks_distance(r.p.strength, sc, 1.1 * m()), crit);
}

TEST_P(WeibullSampling, MedianStrengthScalesAsDiameterToMinusThreeOverM) {
  auto c = criterion(100e6);
  const double ds[] = {0.5e-3, 1e-3, 2e-3, 4e-3};
  const std::size_t n = 10000;
  Particles p;
  for (double d : ds) add(p, n, d);  // one container: all ids distinct
  c->assign_strength(p, range(0, static_cast<Index>(p.size())), seed());

  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  for (std::size_t k = 0; k < 4; ++k) {
    std::vector<double> s(p.strength.begin() + static_cast<std::ptrdiff_t>(k * n),
                          p.strength.begin() + static_cast<std::ptrdiff_t>((k + 1) * n));
    const double x = std::log(ds[k]), y = std::log(median(s));
    sx += x, sy += y, sxx += x * x, sxy += x * y;
  }
  const double slope = (4 * sxy - sx * sy) / (4 * sxx - sx * sx);
  fmt::print("[ measured ] {} m={}: d(ln median)/d(ln d) = {:.5f} (expected {:.5f})\n", name(), m(), slope, -3 / m());
  EXPECT_NEAR(slope / (-3 / m()), 1.0, 0.02);
  // Sensitivity: a -2/m size effect would be outside the tolerance.
  EXPECT_GT(std::abs(slope / (-2 / m()) - 1.0), 0.02);
}

INSTANTIATE_TEST_SUITE_P(Criteria, WeibullSampling,
                         ::testing::Combine(::testing::ValuesIn(criteria()), ::testing::Values(10.0, 5.0)),
                         [](const auto& info) {
                           return std::get<0>(info.param) + "_m" +
                                  std::to_string(static_cast<int>(std::get<1>(info.param)));
                         });

// Every criterion draws the same strength for the same characteristic value,
// seed and id: they share one model, not copies of it.
TEST(Criteria, AllDrawIdenticalStrengths) {
  const auto all = criteria();
  ASSERT_GE(all.size(), 2u) << "nothing to compare";
  auto draw = [](const std::string& name) {
    auto c = make_criterion(name, fmt::format("{{{}: 70 MPa, weibull_modulus: 7, d_0: 1 mm}}", characteristic_param(name)));
    Particles p;
    add(p, 100, 1.3e-3);
    c->assign_strength(p, range(0, 100), 5);
    return p.strength;
  };
  const auto ref = draw(all[0]);
  for (std::size_t k = 1; k < all.size(); ++k) {
    const auto s = draw(all[k]);
    ASSERT_EQ(s.size(), ref.size());
    for (Index i = 0; i < 100; ++i) ASSERT_EQ(s[i], ref[i]) << all[k] << " against " << all[0] << ", " << i;
  }
}

// ---- Which particles may be selected ---------------------------------------

class Eligibility : public ::testing::TestWithParam<std::string> {};

// Far beyond every threshold: 1 MN on the particle, and a uniaxial 1 TPa.
void overload(Bench& r) {
  std::fill(r.force.begin(), r.force.end(), 1e6);
  std::fill(r.stress.begin(), r.stress.end(), diag(0, 0, 1e12));
}

TEST_P(Eligibility, NeitherBelowDlimNorUnbreakableNorWithoutStrength) {
  auto c = make_criterion(GetParam(), "{d_lim: 0.5 mm}");
  Bench r;
  for (double d : {2e-3, 0.6e-3, 0.4e-3, 2e-3, 0.5e-3}) add(r.p, 1, d);
  r.p.flags[3] |= kFlagUnbreakable;
  c->assign_strength(r.p, range(0, 5), 3);
  add(r.p, 1, 2e-3);  // index 5: never given a strength
  r.force.resize(6), r.stress.resize(6);
  overload(r);
  // 2 is below d_lim, 3 is flagged, 5 has no strength; 4 is exactly at d_lim.
  EXPECT_EQ(indices(select(*c, r)), (std::vector<Index>{0, 1, 4}));
}

TEST_P(Eligibility, DefaultDlimIsFixedByTheFirstAssignment) {
  auto c = make_criterion(GetParam(), "{}");
  Bench r;
  add(r.p, 1, 2e-3);
  add(r.p, 1, 1e-3);
  add(r.p, 1, 0.1e-3);
  r.p.flags[2] |= kFlagFixed;               // a boundary piece: not material, never a grain
  c->assign_strength(r.p, range(0, 3), 1);  // d_lim = 0.25 x 1 mm
  add(r.p, 1, 0.26e-3);
  add(r.p, 1, 0.24e-3);
  add(r.p, 1, 0.05e-3);
  c->assign_strength(r.p, range(3, 6), 1);  // fragments: must not lower d_lim
  r.force.resize(6), r.stress.resize(6);
  overload(r);
  EXPECT_EQ(indices(select(*c, r)), (std::vector<Index>{0, 1, 3}));
}

TEST_P(Eligibility, NothingWhenTheKernelDidNotAccumulateWhatItNeeds) {
  auto c = make_criterion(GetParam(), "{}");
  Bench r = particles(*c, 4);
  overload(r);
  const bool stress = c->needs() & kNeedParticleStress;
  BreakageView view{r.p, stress ? std::span<const double>(r.force) : std::span<const double>(),
                    stress ? std::span<const Mat3>() : std::span<const Mat3>(r.stress), 0.0};
  std::vector<FailingParticle> out;
  c->select(view, out);
  EXPECT_TRUE(out.empty());
  // Too short counts as missing too.
  BreakageView shorter{r.p, std::span<const double>(r.force).first(3), std::span<const Mat3>(r.stress).first(3), 0.0};
  c->select(shorter, out);
  EXPECT_TRUE(out.empty());
  EXPECT_EQ(select(*c, r).size(), 4u);  // and with everything given, all four fail
}

INSTANTIATE_TEST_SUITE_P(Criteria, Eligibility, ::testing::ValuesIn(criteria()));
