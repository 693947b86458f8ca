#include <frmdem/measure/critical_state.hpp>

#include <cmath>
#include <stdexcept>
#include <vector>

namespace frmdem {

namespace {

double r_squared(std::span<const double> x, std::span<const double> y, double a, double b) {
  double mean = 0;
  for (const double v : y) mean += v;
  mean /= static_cast<double>(y.size());
  double ss_res = 0, ss_tot = 0;
  for (std::size_t k = 0; k < y.size(); ++k) {
    const double r = y[k] - (a + b * x[k]);
    ss_res += r * r;
    ss_tot += (y[k] - mean) * (y[k] - mean);
  }
  return ss_tot > 0 ? 1 - ss_res / ss_tot : (ss_res == 0 ? 1.0 : 0.0);
}

void check(std::span<const double> x, std::span<const double> y, std::size_t min_n, const char* what) {
  if (x.size() != y.size()) throw std::invalid_argument(std::string(what) + ": x and y differ in length");
  if (x.size() < min_n)
    throw std::invalid_argument(std::string(what) + ": needs at least " + std::to_string(min_n) + " points");
}

}  // namespace

LineFit fit_through_origin(std::span<const double> x, std::span<const double> y) {
  check(x, y, 1, "fit_through_origin");
  double sxy = 0, sxx = 0;
  for (std::size_t k = 0; k < x.size(); ++k) {
    sxy += x[k] * y[k];
    sxx += x[k] * x[k];
  }
  if (!(sxx > 0)) throw std::invalid_argument("fit_through_origin: every x is 0");
  LineFit f;
  f.slope = sxy / sxx;
  f.n = x.size();
  f.r2 = r_squared(x, y, 0, f.slope);
  return f;
}

LineFit fit_line(std::span<const double> x, std::span<const double> y) {
  check(x, y, 2, "fit_line");
  const double n = static_cast<double>(x.size());
  double mx = 0, my = 0;
  for (std::size_t k = 0; k < x.size(); ++k) {
    mx += x[k];
    my += y[k];
  }
  mx /= n;
  my /= n;
  double sxy = 0, sxx = 0;
  for (std::size_t k = 0; k < x.size(); ++k) {
    sxy += (x[k] - mx) * (y[k] - my);
    sxx += (x[k] - mx) * (x[k] - mx);
  }
  if (!(sxx > 0)) throw std::invalid_argument("fit_line: all x are equal");
  LineFit f;
  f.slope = sxy / sxx;
  f.intercept = my - f.slope * mx;
  f.n = x.size();
  f.r2 = r_squared(x, y, f.intercept, f.slope);
  return f;
}

CriticalStateFit fit_critical_state(std::span<const double> p, std::span<const double> q, std::span<const double> e,
                                    double p_a, double xi) {
  if (!(p_a > 0)) throw std::invalid_argument("fit_critical_state: p_a must be positive");
  CriticalStateFit f;
  f.q_p = fit_through_origin(p, q);
  std::vector<double> x(p.size());
  for (std::size_t k = 0; k < p.size(); ++k) x[k] = std::pow(p[k] / p_a, xi);
  f.e_p = fit_line(x, e);
  return f;
}

}  // namespace frmdem
