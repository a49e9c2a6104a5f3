#pragma once
// Parameter uncertainty in the Shimmer form and what it means for a user. Every best-estimate
// solver ends with a 15x15 covariance of (offset b, sensitivity K, alignment R row-major),
// obtained by propagating its own parametrisation's covariance through the conversion to
// (b, K, R) numerically. From that covariance follow the reported standard deviations and the
// predicted errors in user units: calibrated-norm and direction error over the sphere,
// tilt-compensated heading error, gyroscope scale and axis error.
#include <Eigen/Core>
#include <span>
#include <vector>

#include "core/calibration/parameters.hpp"
#include "core/calibration/solution.hpp"

namespace shimmercal::calibration {

using ParameterVector = Eigen::Matrix<double, 15, 1>;
using ParameterCovariance = Eigen::Matrix<double, 15, 15>;

ParameterVector pack(const CalibrationParameters& p);
CalibrationParameters unpack(const ParameterVector& v);
ParameterUncertainty uncertainty_from(const ParameterCovariance& cov);

// Covariance of g(x) for x with covariance `cov_x`, by a forward-difference Jacobian of g
// (`step[i]` is the difference step of x[i]). g maps the solver's parameters to (b, K, R).
template <class G>
ParameterCovariance propagate(const G& g, const Eigen::VectorXd& x, const Eigen::MatrixXd& cov_x,
                              const Eigen::VectorXd& step) {
  const ParameterVector y0 = g(x);
  Eigen::Matrix<double, 15, Eigen::Dynamic> j(15, x.size());
  for (Eigen::Index i = 0; i < x.size(); ++i) {
    Eigen::VectorXd xi = x;
    xi[i] += step[i];
    j.col(i) = (g(xi) - y0) / step[i];
  }
  ParameterCovariance c = j * cov_x * j.transpose();
  return c.allFinite() ? c : ParameterCovariance::Zero();
}

// Deterministic, nearly uniform unit vectors (Fibonacci lattice), the test set of every
// predicted figure.
std::vector<Vec3> fibonacci_sphere(int n);

// Linearised error of the calibrated value c = M̂⁻¹(u - b̂) for the physical vector x when the
// parameters deviate from `p` by δp: δc = J δp. J is 3x15 (row order of pack()).
Eigen::Matrix<double, 3, 15> calibrated_value_jacobian(const CalibrationParameters& p, const Vec3& x);

// Cov(δc) = J cov Jᵀ for that J, for many x. J = -M⁻¹ S(x) where each row of S has five
// non-zeros (offset, gain, three alignment terms), so Cov(δc) = M⁻¹ (S cov Sᵀ) M⁻ᵀ costs a
// fifth of the dense product; the predicted figures evaluate it for hundreds of vectors.
class CalibratedValueCovariance {
 public:
  CalibratedValueCovariance(const CalibrationParameters& p, const ParameterCovariance& cov);
  Mat3 at(const Vec3& x) const;

 private:
  const CalibrationParameters& p_;
  const ParameterCovariance& cov_;
  Mat3 gain_inverse_;
};

struct PredictedVectorErrors {
  double norm_rms_pct = 0;       // RMS over test vectors of the SD of (|c| - |x|) / |x|
  double direction_rms_deg = 0;  // RMS of the SD of the angle between c and x
};
// Test vectors are `unit_directions` scaled by `magnitude` (in the calibrated unit).
PredictedVectorErrors predict_vector_errors(const CalibrationParameters& p, const ParameterCovariance& cov,
                                            double magnitude, std::span<const Vec3> unit_directions);

// Gyroscope: per case axis the calibrated response to a rate about it; scale error = SD of its
// length error (%), axis error = SD of its direction error (deg), RMS over the three axes.
// Gain terms only: the offset's SD is reported on its own.
struct PredictedGyroErrors {
  double scale_rms_pct = 0;
  double axis_rms_deg = 0;
};
PredictedGyroErrors predict_gyro_errors(const CalibrationParameters& p, const ParameterCovariance& cov);

// Tilt-compensated heading error (deg, RMS over attitudes) of a magnetometer whose field has
// magnitude `field` (calibrated unit) and dip `dip_deg`, with gravity known exactly.
double predict_heading_error_deg(const CalibrationParameters& p, const ParameterCovariance& cov, double field,
                                 double dip_deg);

}  // namespace shimmercal::calibration
