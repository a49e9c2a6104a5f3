#include "core/calibration/least_squares.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>
#include <fmt/format.h>

namespace shimmercal::calibration {

Eigen::MatrixXd covariance_from_normal_matrix(const Eigen::MatrixXd& a, double s2, double* conditioning) {
  const Eigen::Index n = a.rows();
  // Jacobi scaling makes the conditioning independent of the parameters' units.
  Eigen::VectorXd d(n);
  for (Eigen::Index i = 0; i < n; ++i) d[i] = a(i, i) > 0 ? 1.0 / std::sqrt(a(i, i)) : 0.0;
  const Eigen::MatrixXd scaled = d.asDiagonal() * a * d.asDiagonal();
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> eig(scaled);
  Eigen::MatrixXd cov = Eigen::MatrixXd::Zero(n, n);
  double cond = 0;
  if (eig.info() == Eigen::Success && n > 0) {
    const Eigen::VectorXd& ev = eig.eigenvalues();
    const double max_ev = ev.maxCoeff();
    cond = max_ev > 0 ? std::max(0.0, ev.minCoeff()) / max_ev : 0.0;
    Eigen::VectorXd inv(n);
    for (Eigen::Index i = 0; i < n; ++i) inv[i] = ev[i] > 1e-12 * max_ev ? 1.0 / ev[i] : 0.0;
    cov = d.asDiagonal() * (eig.eigenvectors() * inv.asDiagonal() * eig.eigenvectors().transpose()) *
          d.asDiagonal() * s2;
  }
  if (!cov.allFinite()) {
    cov.setZero(n, n);
    cond = 0;
  }
  if (conditioning) *conditioning = cond;
  return cov;
}

Result<LeastSquaresFit> levenberg_marquardt(Eigen::VectorXd x0, const NormalEquationsFn& f, const char* what,
                                            const LeastSquaresOptions& options) {
  const Eigen::Index n = x0.size();
  NormalEquations cur, trial;
  cur.reset(n);
  if (!f(x0, cur) || !std::isfinite(cur.cost))
    return make_error("degenerateData", fmt::format("the {} cannot be evaluated at its start point", what),
                      "the data does not describe the expected shape; repeat the step");
  if (cur.residual_count < static_cast<std::size_t>(n))
    return make_error("degenerateData",
                      fmt::format("the {} has {} parameters but only {} measurements", what, n, cur.residual_count),
                      "collect more data");
  cur.symmetrise();

  Eigen::VectorXd x = std::move(x0);
  double lambda = options.initial_lambda;
  int it = 0;
  bool converged = false;
  for (; it < options.max_iterations && !converged; ++it) {
    bool improved = false;
    double new_cost = cur.cost;
    while (lambda < 1e10) {
      Eigen::MatrixXd a = cur.jtj;
      for (Eigen::Index i = 0; i < n; ++i) a(i, i) += lambda * std::max(cur.jtj(i, i), 1e-300);
      const Eigen::VectorXd step = a.ldlt().solve(-cur.jtr);
      if (!step.allFinite()) {
        lambda *= 10;
        continue;
      }
      // Decrease the linearised model promises; when it is below the tolerance the point is
      // a minimum to within noise and further (damped) trials cannot pay off.
      const double predicted = -(2.0 * step.dot(cur.jtr) + step.dot(cur.jtj * step));
      if (predicted <= options.relative_tolerance * cur.cost) {
        converged = true;
        break;
      }
      const Eigen::VectorXd xn = x + step;
      trial.reset(n);
      if (f(xn, trial) && std::isfinite(trial.cost) && trial.cost < cur.cost) {
        trial.symmetrise();
        new_cost = trial.cost;
        x = xn;
        std::swap(cur, trial);
        lambda = std::max(lambda / 10, 1e-12);
        improved = true;
        break;
      }
      lambda *= 10;
    }
    if (!improved) break;
    // After the swap `trial` holds the previous point.
    const double drop = (new_cost <= 0) ? 0 : (trial.cost - new_cost) / std::max(trial.cost, 1e-300);
    if (new_cost <= 0 || drop < options.relative_tolerance) converged = true;
  }

  LeastSquaresFit fit;
  fit.x = x;
  fit.cost = cur.cost;
  fit.residual_count = cur.residual_count;
  fit.iterations = it;
  const double dof = std::max<double>(1.0, double(cur.residual_count) - double(n));
  fit.s2 = std::max(cur.cost / dof, options.s2_floor);
  fit.covariance = covariance_from_normal_matrix(cur.jtj, fit.s2, &fit.conditioning);
  fit.rank_deficient = fit.conditioning < 1e-12;
  if (!fit.x.allFinite())
    return make_error("degenerateData", fmt::format("the {} did not converge to finite values", what),
                      "repeat the step");
  return fit;
}

}  // namespace shimmercal::calibration
