#include "core/calibration/ellipsoid.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <limits>

namespace shimmercal::calibration {
namespace {

Error planar_error(std::size_t n) {
  return make_error("degenerateData",
                    fmt::format("the {} readings lie on a plane or a line, so no ellipsoid is determined", n),
                    "rotate the device through many more attitudes (upside down and on its sides)");
}

bool positive_definite(const Mat3& t) {
  Eigen::SelfAdjointEigenSolver<Mat3> eig(t);
  return eig.info() == Eigen::Success && eig.eigenvalues().minCoeff() > 0 && t.allFinite();
}

// Normal equations of the geometric residual, fixed-size for speed. P = parameters of the
// model; `unpack` turns the parameter vector into (T, b) and `grad` maps the full gradient
// (dr/dT00..T12, dr/db) to the model's parameters.
template <int P>
struct GeometricProblem {
  std::span<const Vec3> points;
  std::span<const double> weights;
  double radius;
  EllipsoidModel model;
  Mat3 base_shape;  // Scaled: T = s * base_shape

  void unpack(const Eigen::VectorXd& x, Mat3& t, Vec3& b) const {
    switch (model) {
      case EllipsoidModel::Full:
        t << x[0], x[3], x[4], x[3], x[1], x[5], x[4], x[5], x[2];
        b = x.segment<3>(6);
        break;
      case EllipsoidModel::Diagonal:
        t = Vec3(x[0], x[1], x[2]).asDiagonal();
        b = x.segment<3>(3);
        break;
      case EllipsoidModel::Scaled:
        t = x[0] * base_shape;
        b = x.segment<3>(1);
        break;
    }
  }

  bool operator()(const Eigen::VectorXd& x, NormalEquations& out) const {
    Mat3 t;
    Vec3 b;
    unpack(x, t, b);
    // Plain arrays: the upper triangle of JᵀJ accumulated by hand is several times faster
    // than a generic rank update for these tiny fixed sizes.
    double ata[P][P] = {};
    double atb[P] = {};
    double cost = 0;
    const std::size_t n = points.size();
    for (std::size_t i = 0; i < n; ++i) {
      const Vec3 v = points[i] - b;
      const Vec3 y = t * v;
      const double len = y.norm();
      if (!(len > 0) || !std::isfinite(len)) return false;
      const Vec3 yn = y / len;
      const double sw = weights.empty() ? 1.0 : std::sqrt(weights[i]);
      const double r = sw * (len - radius);
      const Vec3 db = -(t * yn);
      double j[P];
      if constexpr (P == 9) {
        j[0] = yn[0] * v[0];
        j[1] = yn[1] * v[1];
        j[2] = yn[2] * v[2];
        j[3] = yn[0] * v[1] + yn[1] * v[0];
        j[4] = yn[0] * v[2] + yn[2] * v[0];
        j[5] = yn[1] * v[2] + yn[2] * v[1];
        j[6] = db[0];
        j[7] = db[1];
        j[8] = db[2];
      } else if constexpr (P == 6) {
        j[0] = yn[0] * v[0];
        j[1] = yn[1] * v[1];
        j[2] = yn[2] * v[2];
        j[3] = db[0];
        j[4] = db[1];
        j[5] = db[2];
      } else {
        j[0] = len / x[0];
        j[1] = db[0];
        j[2] = db[1];
        j[3] = db[2];
      }
      for (int a = 0; a < P; ++a) {
        const double ja = j[a] * sw;
        atb[a] += ja * r;
        for (int c = a; c < P; ++c) ata[a][c] += ja * j[c] * sw;
      }
      cost += r * r;
    }
    out.jtj.resize(P, P);
    out.jtr.resize(P);
    for (int a = 0; a < P; ++a) {
      out.jtr[a] = atb[a];
      for (int c = a; c < P; ++c) out.jtj(a, c) = ata[a][c];
    }
    out.cost = cost;
    out.residual_count = n;
    return std::isfinite(cost);
  }
};

template <int P>
Result<EllipsoidFit> run_fit(std::span<const Vec3> points, const Ellipsoid& start, EllipsoidModel model,
                             const EllipsoidFitOptions& options, bool iterate) {
  if (!options.weights.empty() && options.weights.size() != points.size())
    return make_error("internalError", "ellipsoid weights do not match the points");
  GeometricProblem<P> problem{points, options.weights, options.radius, model, start.shape};
  Eigen::VectorXd x0(P);
  switch (model) {
    case EllipsoidModel::Full:
      x0 << start.shape(0, 0), start.shape(1, 1), start.shape(2, 2), start.shape(0, 1), start.shape(0, 2),
          start.shape(1, 2), start.center[0], start.center[1], start.center[2];
      x0.head<6>() *= options.radius;
      break;
    case EllipsoidModel::Diagonal:
      x0 << start.shape(0, 0), start.shape(1, 1), start.shape(2, 2), start.center[0], start.center[1],
          start.center[2];
      x0.head<3>() *= options.radius;
      break;
    case EllipsoidModel::Scaled:
      x0 << options.radius, start.center[0], start.center[1], start.center[2];
      break;
  }
  // NormalEquations::symmetrise works on the dynamic copy; the fixed-size accumulation fills
  // the upper triangle only.
  auto fn = [&problem](const Eigen::VectorXd& x, NormalEquations& out) {
    if (!problem(x, out)) return false;
    out.symmetrise();
    return true;
  };
  LeastSquaresOptions lso;
  lso.s2_floor = options.s2_floor;
  lso.max_iterations = iterate ? options.max_iterations : 0;
  auto lsq = levenberg_marquardt(x0, fn, "ellipsoid fit", lso);
  if (!lsq) return lsq.error();

  EllipsoidFit fit;
  fit.model = model;
  fit.lsq = std::move(*lsq);
  problem.unpack(fit.lsq.x, fit.ellipsoid.shape, fit.ellipsoid.center);
  if (!positive_definite(fit.ellipsoid.shape))
    return make_error("notEllipsoid", "the readings do not lie on an ellipsoid (the fit is not positive definite)",
                      "rotate the device through many more attitudes; keep it away from magnets and metal");
  // Covariance of the full vector.
  Eigen::Matrix<double, 9, P> embed = Eigen::Matrix<double, 9, P>::Zero();
  switch (model) {
    case EllipsoidModel::Full: embed.setIdentity(); break;
    case EllipsoidModel::Diagonal:
      for (int i = 0; i < 3; ++i) {
        embed(i, i) = 1;
        embed(6 + i, 3 + i) = 1;
      }
      break;
    case EllipsoidModel::Scaled: {
      const Mat3& t0 = start.shape;
      embed(0, 0) = t0(0, 0);
      embed(1, 0) = t0(1, 1);
      embed(2, 0) = t0(2, 2);
      embed(3, 0) = t0(0, 1);
      embed(4, 0) = t0(0, 2);
      embed(5, 0) = t0(1, 2);
      for (int i = 0; i < 3; ++i) embed(6 + i, 1 + i) = 1;
      break;
    }
  }
  const Eigen::Matrix<double, P, P> cov = fit.lsq.covariance;
  fit.covariance = embed * cov * embed.transpose();
  if (!fit.covariance.allFinite()) fit.covariance.setZero();
  double ss = 0;
  for (const Vec3& u : points) {
    const double d = fit.ellipsoid.apply(u).norm() - options.radius;
    ss += d * d;
  }
  fit.rms_residual = points.empty() ? 0 : std::sqrt(ss / double(points.size())) / options.radius;
  return fit;
}

}  // namespace

EllipsoidVector to_vector(const Ellipsoid& e) {
  EllipsoidVector v;
  v << e.shape(0, 0), e.shape(1, 1), e.shape(2, 2), e.shape(0, 1), e.shape(0, 2), e.shape(1, 2), e.center[0],
      e.center[1], e.center[2];
  return v;
}

Ellipsoid from_vector(const EllipsoidVector& v) {
  Ellipsoid e;
  e.shape << v[0], v[3], v[4], v[3], v[1], v[5], v[4], v[5], v[2];
  e.center = v.segment<3>(6);
  return e;
}

int parameter_count(EllipsoidModel m) {
  switch (m) {
    case EllipsoidModel::Full: return 9;
    case EllipsoidModel::Diagonal: return 6;
    case EllipsoidModel::Scaled: return 4;
  }
  return 9;
}

Result<Ellipsoid> fit_ellipsoid_algebraic(std::span<const Vec3> points) {
  const std::size_t n = points.size();
  if (n < 10)
    return make_error("degenerateData", fmt::format("an ellipsoid needs at least 10 readings, got {}", n),
                      "collect more data");
  // Normalise for conditioning: zero mean, unit RMS radius.
  Vec3 mean = Vec3::Zero();
  for (const Vec3& p : points) mean += p;
  mean /= double(n);
  double ms = 0;
  for (const Vec3& p : points) ms += (p - mean).squaredNorm();
  const double scale = std::sqrt(ms / double(n));
  if (!(scale > 0) || !std::isfinite(scale)) return planar_error(n);

  double acc[10][10] = {};
  const double inv_scale = 1.0 / scale;
  for (const Vec3& p : points) {
    const double x = (p.x() - mean.x()) * inv_scale, y = (p.y() - mean.y()) * inv_scale,
                 z = (p.z() - mean.z()) * inv_scale;
    const double d[10] = {x * x, y * y, z * z, 2 * y * z, 2 * x * z, 2 * x * y, 2 * x, 2 * y, 2 * z, 1.0};
    for (int a = 0; a < 10; ++a)
      for (int b = a; b < 10; ++b) acc[a][b] += d[a] * d[b];
  }
  Eigen::Matrix<double, 10, 10> s;
  for (int a = 0; a < 10; ++a)
    for (int b = a; b < 10; ++b) s(a, b) = s(b, a) = acc[a][b];
  const Eigen::Matrix<double, 6, 6> s11 = s.topLeftCorner<6, 6>();
  const Eigen::Matrix<double, 6, 4> s12 = s.topRightCorner<6, 4>();
  const Eigen::Matrix<double, 4, 4> s22 = s.bottomRightCorner<4, 4>();
  Eigen::LDLT<Eigen::Matrix<double, 4, 4>> s22f(s22);
  const Eigen::Vector4d s22d = s22f.vectorD();
  if (s22f.info() != Eigen::Success || !(s22d.minCoeff() > 1e-12 * s22d.maxCoeff())) return planar_error(n);
  const Eigen::Matrix<double, 4, 6> s22_inv_s21 = s22f.solve(s12.transpose());
  const Eigen::Matrix<double, 6, 6> sred = s11 - s12 * s22_inv_s21;

  // Constraint 4ac - b² > 0 generalised to 3D with k = 4 (Li & Griffiths): C1 v = ...
  constexpr double k = 4.0;
  Eigen::Matrix<double, 6, 6> c1 = Eigen::Matrix<double, 6, 6>::Zero();
  c1.topLeftCorner<3, 3>().setConstant(k / 2 - 1);
  for (int i = 0; i < 3; ++i) c1(i, i) = -1;
  for (int i = 3; i < 6; ++i) c1(i, i) = -k;
  const Eigen::Matrix<double, 6, 6> m = c1.inverse() * sred;
  Eigen::EigenSolver<Eigen::Matrix<double, 6, 6>> eig(m);
  if (eig.info() != Eigen::Success) return planar_error(n);
  int best = -1;
  double best_value = -std::numeric_limits<double>::infinity();
  for (int i = 0; i < 6; ++i) {
    const auto ev = eig.eigenvalues()[i];
    if (std::abs(ev.imag()) > 1e-9 * std::max(1.0, std::abs(ev.real()))) continue;
    if (ev.real() > best_value) {
      best_value = ev.real();
      best = i;
    }
  }
  if (best < 0) return make_error("notEllipsoid", "no ellipsoid fits the readings", "rotate the device further");
  const Eigen::Matrix<double, 6, 1> v1 = eig.eigenvectors().col(best).real();
  const Eigen::Vector4d v2 = -s22_inv_s21 * v1;

  Mat3 a;
  a << v1[0], v1[5], v1[4], v1[5], v1[1], v1[3], v1[4], v1[3], v1[2];
  Vec3 lin(v2[0], v2[1], v2[2]);
  double d0 = v2[3];
  if (a.trace() < 0) {
    a = -a;
    lin = -lin;
    d0 = -d0;
  }
  const Eigen::FullPivLU<Mat3> alu(a);
  if (!alu.isInvertible()) return make_error("notEllipsoid", "the fitted quadric is not an ellipsoid", "rotate the device further");
  const Vec3 ctr = -alu.solve(lin);
  const double kk = ctr.dot(a * ctr) - d0;
  if (!(kk > 0)) return make_error("notEllipsoid", "the fitted quadric is not an ellipsoid", "rotate the device further");
  const Mat3 q = a / kk;
  Eigen::SelfAdjointEigenSolver<Mat3> qe(q);
  if (qe.info() != Eigen::Success || !(qe.eigenvalues().minCoeff() > 0))
    return make_error("notEllipsoid", "the fitted quadric is not an ellipsoid (it is a hyperboloid)",
                      "rotate the device through many more attitudes");
  const Mat3 t = qe.eigenvectors() * qe.eigenvalues().cwiseSqrt().asDiagonal() * qe.eigenvectors().transpose();
  Ellipsoid e;
  e.center = mean + scale * ctr;
  e.shape = t / scale;
  if (!e.center.allFinite() || !e.shape.allFinite()) return planar_error(n);
  return e;
}

Result<Ellipsoid> fit_sphere_with_shape(std::span<const Vec3> points, const Mat3& shape) {
  const std::size_t n = points.size();
  if (n < 4) return make_error("degenerateData", fmt::format("a sphere needs at least 4 readings, got {}", n), "collect more data");
  // y = S u; |y - c|² = r²  <=>  2 yᵀc + (r² - |c|²) = |y|², solved around the mean of y.
  Vec3 ym = Vec3::Zero();
  for (const Vec3& u : points) ym += shape * u;
  ym /= double(n);
  Eigen::Matrix4d ata = Eigen::Matrix4d::Zero();
  Eigen::Vector4d atb = Eigen::Vector4d::Zero();
  for (const Vec3& u : points) {
    const Vec3 y = shape * u - ym;
    const Eigen::Vector4d row(2 * y.x(), 2 * y.y(), 2 * y.z(), 1.0);
    ata.selfadjointView<Eigen::Upper>().rankUpdate(row);
    atb += row * y.squaredNorm();
  }
  ata.triangularView<Eigen::StrictlyLower>() = ata.transpose();
  Eigen::LDLT<Eigen::Matrix4d> f(ata);
  const Eigen::Vector4d dd = f.vectorD();
  if (f.info() != Eigen::Success || !(dd.minCoeff() > 1e-12 * dd.maxCoeff())) return planar_error(n);
  const Eigen::Vector4d sol = f.solve(atb);
  const Vec3 c = sol.head<3>();
  const double r2 = sol[3] + c.squaredNorm();
  const Eigen::FullPivLU<Mat3> slu(shape);
  if (!(r2 > 0) || !slu.isInvertible()) return planar_error(n);
  Ellipsoid e;
  e.center = slu.solve(c + ym);
  e.shape = shape / std::sqrt(r2);
  if (!e.center.allFinite() || !e.shape.allFinite()) return planar_error(n);
  return e;
}

Result<EllipsoidFit> refine_ellipsoid(std::span<const Vec3> points, const Ellipsoid& start, EllipsoidModel model,
                                      const EllipsoidFitOptions& options) {
  if (points.size() < std::size_t(parameter_count(model)))
    return make_error("degenerateData",
                      fmt::format("{} readings cannot determine {} parameters", points.size(), parameter_count(model)),
                      "collect more data");
  switch (model) {
    case EllipsoidModel::Full: return run_fit<9>(points, start, model, options, true);
    case EllipsoidModel::Diagonal: return run_fit<6>(points, start, model, options, true);
    case EllipsoidModel::Scaled: return run_fit<4>(points, start, model, options, true);
  }
  return make_error("internalError", "unknown ellipsoid model");
}

Result<EllipsoidFit> evaluate_ellipsoid(std::span<const Vec3> points, const Ellipsoid& e,
                                        const EllipsoidFitOptions& options) {
  if (points.size() < 9) return make_error("degenerateData", "too few readings", "collect more data");
  return run_fit<9>(points, e, EllipsoidModel::Full, options, false);
}

}  // namespace shimmercal::calibration
