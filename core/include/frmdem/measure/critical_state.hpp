// Critical-state lines from a set of runs (the paper's Figs. 12-13, Eq. 11):
// q = M p through the origin, and e_c = e_Gamma - lambda_c (p / p_a)^xi,
// a straight line in (p / p_a)^xi.
#pragma once
#include <cstddef>
#include <span>

namespace frmdem {

struct LineFit {
  double slope = 0, intercept = 0;
  double r2 = 0;        // 1 - SS_res / SS_tot, SS_tot about the mean of y (also for the line through the origin)
  std::size_t n = 0;
};

// Least squares y = slope x (intercept 0). Needs n >= 1 and some x != 0.
LineFit fit_through_origin(std::span<const double> x, std::span<const double> y);
// Least squares y = intercept + slope x. Needs n >= 2 distinct x.
LineFit fit_line(std::span<const double> x, std::span<const double> y);

struct CriticalStateFit {
  LineFit q_p;             // q = M p: slope = M
  LineFit e_p;             // e = e_Gamma - lambda (p/p_a)^xi: intercept = e_Gamma, slope = -lambda
  double M() const { return q_p.slope; }
  double e_gamma() const { return e_p.intercept; }
  double lambda() const { return -e_p.slope; }
};

// p, q in Pa, e the critical void ratios; p_a the atmospheric pressure.
CriticalStateFit fit_critical_state(std::span<const double> p, std::span<const double> q, std::span<const double> e,
                                    double p_a = 101325.0, double xi = 0.7);

}  // namespace frmdem
