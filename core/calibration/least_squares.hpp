#pragma once
// Damped Gauss-Newton (Levenberg-Marquardt) for the small dense problems of the best-estimate
// solvers (4..12 parameters, up to ~10^4 residuals). The problem supplies its normal equations
// (JᵀJ, Jᵀr, rᵀr) directly, so large residual sets never materialise a Jacobian. The result
// carries the parameter covariance s² (JᵀJ)⁻¹ at the solution and a conditioning figure, so
// callers can tell a well-determined fit from a degenerate one.
#include <Eigen/Core>
#include <cstddef>
#include <functional>

#include "core/util/error.hpp"

namespace shimmercal::calibration {

struct NormalEquations {
  Eigen::MatrixXd jtj;  // n x n
  Eigen::VectorXd jtr;  // n
  double cost = 0;      // sum of squared residuals
  std::size_t residual_count = 0;

  void reset(Eigen::Index n) {
    jtj.setZero(n, n);
    jtr.setZero(n);
    cost = 0;
    residual_count = 0;
  }
  // Adds one residual r with gradient row j (the upper triangle is filled; symmetrise() after).
  template <class Row>
  void add(const Row& j, double r) {
    jtj.template selfadjointView<Eigen::Upper>().rankUpdate(j.transpose());
    jtr.noalias() += j.transpose() * r;
    cost += r * r;
    ++residual_count;
  }
  void symmetrise() { jtj.template triangularView<Eigen::StrictlyLower>() = jtj.transpose(); }
};

// Fills `out` at x (call out.reset first); false when the point cannot be evaluated (a
// non-finite residual or parameters outside the model's domain).
using NormalEquationsFn = std::function<bool(const Eigen::VectorXd& x, NormalEquations& out)>;

struct LeastSquaresOptions {
  int max_iterations = 60;
  double relative_tolerance = 1e-10;  // converged when the cost drops (or would drop) by less than this fraction
  double initial_lambda = 1e-3;
  // Residuals weighted by measured noise: s² is at least this (1 keeps the noise-derived
  // covariance when the fit happens to be better than the noise). 0 for unweighted residuals.
  double s2_floor = 0.0;
};

struct LeastSquaresFit {
  Eigen::VectorXd x;
  double cost = 0;
  std::size_t residual_count = 0;
  int iterations = 0;
  double s2 = 0;                // cost / (residuals - parameters), floored per the options
  Eigen::MatrixXd covariance;   // s² (JᵀJ)⁻¹ (pseudo-inverse when rank deficient)
  double conditioning = 0;      // smallest / largest eigenvalue of the Jacobi-scaled JᵀJ
  bool rank_deficient = false;  // conditioning below 1e-12: some parameter is not determined
};

// Fails with code "degenerateData" when the start point cannot be evaluated or there are
// fewer residuals than parameters; the message names `what` (e.g. "magnetometer ellipsoid").
Result<LeastSquaresFit> levenberg_marquardt(Eigen::VectorXd x0, const NormalEquationsFn& f, const char* what,
                                            const LeastSquaresOptions& options = {});

// Covariance s² A⁻¹ of symmetric positive semi-definite normal matrix A, with Jacobi scaling;
// returns the conditioning (smallest / largest scaled eigenvalue) through `conditioning`.
Eigen::MatrixXd covariance_from_normal_matrix(const Eigen::MatrixXd& a, double s2, double* conditioning);

}  // namespace shimmercal::calibration
