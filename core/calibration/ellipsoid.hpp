#pragma once
// Ellipsoid fitting for sphere-constraint calibration. Readings u of a vector of constant
// magnitude lie on the ellipsoid |T (u - b)| = radius, with T symmetric positive definite;
// T = polar factor of (K R)⁻¹, so the fit gives offset, gains and non-orthogonality but not
// the rotation to the case frame (which needs a directional reference).
//
// - fit_ellipsoid_algebraic: Li & Griffiths (2004) ellipsoid-specific direct fit (k = 4), one
//   generalised symmetric eigenproblem; robust start and the estimator of choice on partial
//   coverage.
// - fit_sphere_with_shape: linear fit of offset and radius for a known shape (datasheet
//   gains), the most robust estimate there is.
// - refine_ellipsoid: geometric Levenberg-Marquardt on r_i = sqrt(w_i)(|T(u_i - b)| - radius)
//   for three model orders (full 9, diagonal 6, scaled 4 parameters), with the covariance of
//   the full parameter vector (T00 T11 T22 T01 T02 T12 b0 b1 b2).
#include <Eigen/Core>
#include <optional>
#include <span>

#include "core/calibration/least_squares.hpp"
#include "core/util/error.hpp"
#include "core/util/math.hpp"

namespace shimmercal::calibration {

struct Ellipsoid {
  Vec3 center = Vec3::Zero();  // offset b, counts
  Mat3 shape = Mat3::Identity();  // T, symmetric positive definite
  // Calibrated vector (up to a rotation) of a reading.
  Vec3 apply(const Vec3& u) const { return shape * (u - center); }
};

using EllipsoidVector = Eigen::Matrix<double, 9, 1>;  // T00 T11 T22 T01 T02 T12 b0 b1 b2
using EllipsoidCovariance = Eigen::Matrix<double, 9, 9>;
EllipsoidVector to_vector(const Ellipsoid& e);
Ellipsoid from_vector(const EllipsoidVector& v);

// Errors: "degenerateData" (fewer than 10 points, planar or collinear data: the scatter
// matrix is singular) and "notEllipsoid" (the best quadric is no ellipsoid). The result is
// scaled to radius 1.
Result<Ellipsoid> fit_ellipsoid_algebraic(std::span<const Vec3> points);

// |shape (u - b)| = r for a fixed shape: linear in (b, r² - |shape b|²). Result scaled to
// radius 1 (shape / r). Error "degenerateData" for fewer than 4 points or coplanar data.
Result<Ellipsoid> fit_sphere_with_shape(std::span<const Vec3> points, const Mat3& shape);

enum class EllipsoidModel : uint8_t {
  Full,      // symmetric T (6) + b (3)
  Diagonal,  // diagonal T (3) + b (3): gains per raw axis, no cross terms
  Scaled,    // T = s T0 for a given T0 (1) + b (3): offset and overall scale only
};
int parameter_count(EllipsoidModel m);

struct EllipsoidFit {
  Ellipsoid ellipsoid;
  EllipsoidModel model = EllipsoidModel::Full;
  LeastSquaresFit lsq;             // in the model's own parameters
  EllipsoidCovariance covariance;  // of the full vector; fixed parameters have zero variance
  double rms_residual = 0;         // unweighted RMS of |T(u - b)| - radius, relative to radius
};

struct EllipsoidFitOptions {
  double radius = 1.0;
  std::span<const double> weights;  // per point, empty = all 1
  double s2_floor = 0.0;            // see LeastSquaresOptions
  int max_iterations = 60;
};

// Geometric refinement from `start`, an ellipsoid of radius 1 as the direct fits return it. The result
// satisfies |T (u - b)| = options.radius, so T maps counts to the calibrated unit. For Scaled
// the shape stays proportional to start.shape, for Diagonal the off-diagonal terms are dropped.
Result<EllipsoidFit> refine_ellipsoid(std::span<const Vec3> points, const Ellipsoid& start, EllipsoidModel model,
                                      const EllipsoidFitOptions& options = {});

// Covariance of the full vector for a fit evaluated at `e` without iterating (used to judge
// the algebraic estimate with the geometric residual).
Result<EllipsoidFit> evaluate_ellipsoid(std::span<const Vec3> points, const Ellipsoid& e,
                                        const EllipsoidFitOptions& options = {});

}  // namespace shimmercal::calibration
