// Ellipsoid and sphere fits, the least-squares solver, sphere coverage and the propagation
// of parameter covariance to predicted errors.
#include <gtest/gtest.h>

#include "core/calibration/coverage.hpp"
#include "core/calibration/ellipsoid.hpp"
#include "core/calibration/least_squares.hpp"
#include "core/calibration/uncertainty.hpp"
#include "core/sim/metrics.hpp"
#include "core/sim/random.hpp"
#include "tests/unit/monte_carlo.hpp"

namespace shimmercal::calibration {
namespace {

// Readings u = M x + b of unit vectors x for a gain matrix with soft iron and rotation.
struct Truth {
  Mat3 m;
  Vec3 b;
};
Truth truth() {
  Mat3 m;
  m << 640, 12, -9, 8, 690, 15, -11, 6, 600;
  return {m * rotation_from_vector(Vec3(0.02, -0.01, 0.03)), Vec3(35, -20, 48)};
}
std::vector<Vec3> readings(const Truth& t, const std::vector<Vec3>& dirs, double noise, sim::Rng& rng) {
  std::vector<Vec3> out;
  for (const Vec3& x : dirs) out.push_back(t.m * x + t.b + rng.normal3(noise));
  return out;
}

TEST(Ellipsoid, AlgebraicFitRecoversAnExactEllipsoid) {
  const Truth t = truth();
  sim::Rng rng(1);
  const auto pts = readings(t, fibonacci_sphere(300), 0.0, rng);
  auto e = fit_ellipsoid_algebraic(pts);
  ASSERT_TRUE(e.ok()) << e.error().message;
  EXPECT_LT((e->center - t.b).norm(), 1e-6);
  for (const Vec3& u : pts) EXPECT_NEAR(e->apply(u).norm(), 1.0, 1e-9);
  // T is the symmetric factor of M⁻¹: T M is orthogonal.
  const Mat3 o = e->shape * t.m;
  EXPECT_LT((o * o.transpose() - Mat3::Identity()).norm(), 1e-8);
}

TEST(Ellipsoid, GeometricRefinementIsUnbiasedAndItsCovarianceHonest) {
  const Truth t = truth();
  std::vector<double> err, sd;
  for (int trial = 0; trial < 60; ++trial) {
    sim::Rng rng(100 + uint64_t(trial));
    std::vector<Vec3> dirs;
    for (int i = 0; i < 800; ++i) dirs.push_back(rng.unit_vector());
    const auto pts = readings(t, dirs, 2.0, rng);
    auto alg = fit_ellipsoid_algebraic(pts);
    ASSERT_TRUE(alg.ok());
    auto fit = refine_ellipsoid(pts, *alg, EllipsoidModel::Full);
    ASSERT_TRUE(fit.ok());
    EXPECT_FALSE(fit->lsq.rank_deficient);
    err.push_back(fit->ellipsoid.center.x() - t.b.x());
    sd.push_back(std::sqrt(fit->covariance(6, 6)));
  }
  const double mc = testing::sample_sd(err), predicted = testing::median(sd);
  EXPECT_NEAR(testing::mean(err), 0.0, 3 * mc / std::sqrt(60.0));
  EXPECT_GT(predicted / mc, 1 / 1.4);
  EXPECT_LT(predicted / mc, 1.4);
}

TEST(Ellipsoid, ReducedModelsFitDataOfTheirOwnForm) {
  sim::Rng rng(2);
  const Vec3 b(10, -5, 3);
  const Vec3 gains(600, 650, 580);
  std::vector<Vec3> pts;
  for (const Vec3& x : fibonacci_sphere(200)) pts.push_back(Vec3(gains.cwiseProduct(x)) + b);
  Ellipsoid start;
  start.center = Vec3::Zero();
  start.shape = Vec3(1 / 610.0, 1 / 610.0, 1 / 610.0).asDiagonal();
  auto diag = refine_ellipsoid(pts, start, EllipsoidModel::Diagonal);
  ASSERT_TRUE(diag.ok());
  EXPECT_LT((diag->ellipsoid.center - b).norm(), 1e-6);
  EXPECT_NEAR(diag->ellipsoid.shape(1, 1), 1 / 650.0, 1e-10);
  EXPECT_EQ(diag->covariance(3, 3), 0.0);  // the cross terms are not estimated
  start.shape = Vec3(1 / 600.0, 1 / 650.0, 1 / 580.0).asDiagonal() * 0.9;
  EllipsoidFitOptions two;
  two.radius = 2.0;
  auto scaled = refine_ellipsoid(pts, start, EllipsoidModel::Scaled, two);
  ASSERT_TRUE(scaled.ok());
  EXPECT_LT((scaled->ellipsoid.center - b).norm(), 1e-6);
  EXPECT_NEAR(scaled->ellipsoid.apply(pts[7]).norm(), 2.0, 1e-9);
}

TEST(Ellipsoid, DegenerateDataIsRefusedWithoutNaN) {
  std::vector<Vec3> ring, line, few;
  for (int i = 0; i < 100; ++i) {
    const double a = 2 * kPi * i / 100;
    ring.emplace_back(500 * std::cos(a), 500 * std::sin(a), 0);
    line.emplace_back(i, 2 * i, 3 * i);
  }
  few.assign(ring.begin(), ring.begin() + 5);
  for (const auto* pts : {&ring, &line, &few}) {
    auto a = fit_ellipsoid_algebraic(*pts);
    ASSERT_FALSE(a.ok());
    EXPECT_TRUE(a.error().code == "degenerateData" || a.error().code == "notEllipsoid") << a.error().code;
  }
  EXPECT_FALSE(fit_sphere_with_shape(line, Mat3::Identity()).ok());
  const std::vector<Vec3> same(50, Vec3(1, 2, 3));
  EXPECT_FALSE(fit_sphere_with_shape(same, Mat3::Identity()).ok());
  EXPECT_FALSE(fit_ellipsoid_algebraic(same).ok());
}

TEST(Ellipsoid, SphereWithAKnownShape) {
  const Mat3 shape = Vec3(1 / 600.0, 1 / 650.0, 1 / 580.0).asDiagonal();
  const Vec3 b(-30, 12, 70);
  std::vector<Vec3> pts;
  for (const Vec3& x : fibonacci_sphere(100)) pts.push_back(Vec3(shape.inverse() * x * 0.7) + b);
  auto e = fit_sphere_with_shape(pts, shape);
  ASSERT_TRUE(e.ok());
  EXPECT_LT((e->center - b).norm(), 1e-8);
  EXPECT_NEAR(e->apply(pts[3]).norm(), 1.0, 1e-10);
}

TEST(LeastSquares, LinearProblemGivesTheExactSolutionAndCovariance) {
  // y = 2 + 3 t with noise 0.1; covariance s² (XᵀX)⁻¹.
  sim::Rng rng(3);
  std::vector<double> t, y;
  for (int i = 0; i < 50; ++i) {
    t.push_back(i * 0.1);
    y.push_back(2 + 3 * t.back() + rng.normal(0.1));
  }
  auto f = [&](const Eigen::VectorXd& x, NormalEquations& ne) {
    for (std::size_t i = 0; i < t.size(); ++i) ne.add(Eigen::RowVector2d(1, t[i]), x[0] + x[1] * t[i] - y[i]);
    ne.symmetrise();
    return true;
  };
  auto fit = levenberg_marquardt(Eigen::Vector2d(0, 0), f, "line");
  ASSERT_TRUE(fit.ok());
  Eigen::MatrixXd x(50, 2);
  Eigen::VectorXd yy(50);
  for (int i = 0; i < 50; ++i) {
    x(i, 0) = 1;
    x(i, 1) = t[std::size_t(i)];
    yy[i] = y[std::size_t(i)];
  }
  const Eigen::VectorXd exact = (x.transpose() * x).ldlt().solve(x.transpose() * yy);
  EXPECT_LT((fit->x - exact).norm(), 1e-6);  // noise SD of the slope is ~0.005
  const double s2 = (x * exact - yy).squaredNorm() / 48;
  const Eigen::MatrixXd cov = s2 * (x.transpose() * x).inverse();
  EXPECT_LT((fit->covariance - cov).norm(), 1e-6 * cov.norm());
  EXPECT_FALSE(fit->rank_deficient);
}

TEST(LeastSquares, AnUndeterminedParameterIsFlaggedNotNaN) {
  auto f = [](const Eigen::VectorXd& x, NormalEquations& ne) {
    for (int i = 0; i < 10; ++i) ne.add(Eigen::RowVector2d(1, 1), x[0] + x[1] - i);  // only the sum is known
    ne.symmetrise();
    return true;
  };
  auto fit = levenberg_marquardt(Eigen::Vector2d(0, 0), f, "sum");
  ASSERT_TRUE(fit.ok());
  EXPECT_TRUE(fit->rank_deficient);
  EXPECT_TRUE(fit->covariance.allFinite() && fit->x.allFinite());
  auto bad = [](const Eigen::VectorXd&, NormalEquations&) { return false; };
  EXPECT_EQ(levenberg_marquardt(Eigen::Vector2d(0, 0), bad, "nothing").error().code, "degenerateData");
}

TEST(SphereCoverage, BinsHaveEqualAreaAndPolesAreTracked) {
  SphereCoverage c;
  sim::Rng rng(4);
  for (int i = 0; i < 200000; ++i) c.add(rng.unit_vector());
  for (int b = 0; b < SphereCoverage::kBins; ++b) EXPECT_NEAR(c.count(b), 2000, 200) << b;
  EXPECT_EQ(c.covered_pct(), 100.0);
  EXPECT_EQ(c.gap_score(), 0.0);
  for (double g : c.pole_gap_deg()) EXPECT_LT(g, 2.0);

  SphereCoverage cap;
  for (const Vec3& d : fibonacci_sphere(5000))
    if (d.z() > 0.8) cap.add(d);
  EXPECT_NEAR(cap.covered_pct(), 10.0, 1e-9);  // one band of ten
  EXPECT_GT(cap.gap_score(), 85.0);
  EXPECT_LT(cap.pole_gap_deg()[4], 2.0);        // +z
  EXPECT_GT(cap.pole_gap_deg()[5], 140.0);      // -z
  EXPECT_NEAR(cap.pole_gap_deg()[0], std::acos(0.6) * kDegPerRad, 2.0);  // nearest: (0.6, 0, 0.8)
  cap.add(Vec3::Zero());                        // ignored, no NaN
  EXPECT_EQ(pole_name(5), "-z");
}

TEST(Uncertainty, PackUnpackAndPredictedErrorsMatchPerturbedParameters) {
  CalibrationParameters p;
  p.offset = Vec3(2047, 2030, 2060);
  p.sensitivity = Vec3(83, 84, 82);
  p.alignment = rotation_from_vector(Vec3(0.01, 0.02, -0.01));
  EXPECT_EQ(unpack(pack(p)), p);
  // A covariance with offset, gain and alignment terms; realised errors of perturbed
  // parameters, RMS over the perturbations, against the prediction.
  ParameterCovariance cov = ParameterCovariance::Zero();
  for (int i = 0; i < 3; ++i) cov(i, i) = 0.5 * 0.5;
  for (int i = 3; i < 6; ++i) cov(i, i) = std::pow(0.002 * 83, 2);
  for (int i = 6; i < 15; ++i) cov(i, i) = std::pow(0.003, 2);
  const auto dirs = fibonacci_sphere(200);
  const auto pred = predict_vector_errors(p, cov, kStandardGravity, dirs);
  sim::Rng rng(5);
  const Eigen::Matrix<double, 15, 15> l = cov.llt().matrixL();
  double ms_norm = 0, ms_dir = 0;
  const int n = 400;
  for (int k = 0; k < n; ++k) {
    ParameterVector z;
    for (int i = 0; i < 15; ++i) z[i] = rng.normal();
    const CalibrationParameters q = unpack(pack(p) + l * z);
    sim::Rng r2(6);
    const auto e = sim::vector_errors(q, p, kStandardGravity, 300, r2);
    ms_norm += e.norm_pct.rms * e.norm_pct.rms;
    ms_dir += e.direction_deg.rms * e.direction_deg.rms;
  }
  EXPECT_NEAR(std::sqrt(ms_norm / n) / pred.norm_rms_pct, 1.0, 0.1);
  EXPECT_NEAR(std::sqrt(ms_dir / n) / pred.direction_rms_deg, 1.0, 0.1);
  // Gyroscope figures leave the offset out.
  ParameterCovariance offset_only = ParameterCovariance::Zero();
  offset_only.topLeftCorner<3, 3>() = Mat3::Identity();
  EXPECT_EQ(predict_gyro_errors(p, offset_only).scale_rms_pct, 0.0);
  const auto u = uncertainty_from(cov);
  EXPECT_NEAR(u.offset_sd.x(), 0.5, 1e-12);
  EXPECT_NEAR(u.alignment_sd(2, 1), 0.003, 1e-12);
}

TEST(Uncertainty, SparseValueCovarianceEqualsTheJacobianProduct) {
  // CalibratedValueCovariance is J cov Jᵀ computed from J's sparsity; it must be that product.
  sim::Rng rng(11);
  CalibrationParameters p;
  p.offset = Vec3(2047.0, 2030.0, 2071.0);
  p.sensitivity = Vec3(83.1, 82.4, 84.0);
  p.alignment << 0.99, 0.02, -0.05, -0.01, 0.998, 0.03, 0.04, -0.02, 0.997;
  Eigen::Matrix<double, 15, 15> a;
  for (int i = 0; i < 15; ++i)
    for (int j = 0; j < 15; ++j) a(i, j) = rng.normal();
  const ParameterCovariance cov = a * a.transpose() * 1e-4;
  const CalibratedValueCovariance fast(p, cov);
  for (const Vec3& d : fibonacci_sphere(20)) {
    const Vec3 x = d * kStandardGravity;
    const Eigen::Matrix<double, 3, 15> j = calibrated_value_jacobian(p, x);
    const Mat3 dense = j * cov * j.transpose();
    EXPECT_LT((fast.at(x) - dense).norm(), 1e-12 * dense.norm()) << x.transpose();
  }
}

}  // namespace
}  // namespace shimmercal::calibration
