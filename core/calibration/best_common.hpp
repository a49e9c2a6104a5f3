#pragma once
// Pieces shared by the best-estimate solvers (internal to core/calibration): statistics of
// sample ranges, the still poses of a run's steps, datasheet defaults of a run's sensors and
// the accelerometer used as gravity reference.
#include <optional>
#include <string>
#include <vector>

#include "core/calibration/best.hpp"
#include "core/calibration/still_intervals.hpp"
#include "core/calibration/uncertainty.hpp"

namespace shimmercal::calibration::best {

// Mean and per-axis sample variance of samples [begin, end) of a series.
struct RangeStats {
  Vec3 mean = Vec3::Zero();
  Vec3 variance = Vec3::Zero();
  std::size_t n = 0;
  double t_begin_s = 0, t_end_s = 0;
};
RangeStats stats_of(const SensorSeries& s, std::size_t begin, std::size_t end);

// Steps captured while the device is held still ("x+".."z-", "pose", "stationary").
bool is_static_step(const std::string& step);

// A still stretch of one step capture.
struct StillPose {
  const StepCapture* step = nullptr;
  StillInterval interval;        // sample range, valid for every series of the step
  std::optional<Face> face;      // set for a face step
  std::string label;             // for messages: "x+", "pose 3", "multi-pose at 12.5 s"
};

// Segmentation settings of the best solvers.
SegmentationConfig segmentation_config();

// Noise of the accelerometer (and gyroscope) from the static steps of a run: the median of the
// per-step variances, robust to one step where the device moved. nullopt without static steps.
std::optional<NoiseLevels> static_step_noise(const CalibrationRun& run, SensorKind accel);

// Still poses of a run. Static steps count whole unless the device moved during them (then
// their longest still stretch, with a warning); the other steps are segmented. Every face's
// latest capture only. `noise` as from static_step_noise (the quietest stretch otherwise).
std::vector<StillPose> still_poses(const CalibrationRun& run, SensorKind accel, const std::optional<NoiseLevels>& noise,
                                   std::vector<Warning>& warnings);

// Datasheet parameters of a sensor of the run's device at its recorded range.
std::optional<CalibrationParameters> datasheet(const DeviceInfo& device, SensorKind sensor);

// The accelerometer giving gravity directions for a run: calibrated from the context, else
// solved from a related accelerometer run, else fitted to the run's own still poses (12 or
// more), else the datasheet defaults of a streaming accelerometer (a warning says which).
struct AccelReference {
  SensorKind sensor = SensorKind::LnAccel;
  CalibrationParameters parameters;
  std::string source;  // "context", "related run", "this run", "datasheet"
};
std::optional<AccelReference> accel_reference(const CalibrationRun& run, const BestContext& ctx,
                                              std::vector<Warning>& warnings);

// Adds the predicted-error warning / refusal logic's common form.
Warning warning(std::string code, std::string message, std::string hint);

// Orthogonal factor of the polar decomposition m = Q S (S symmetric positive semi-definite).
Mat3 orthogonal_factor(const Mat3& m);

// Rotation (or, for det_sign < 0, rotation-reflection) Q minimising Σ w_i |Q a_i - b_i|².
Mat3 weighted_kabsch(const std::vector<Vec3>& a, const std::vector<Vec3>& b, const std::vector<double>& w,
                     double det_sign);

Mat3 skew(const Vec3& v);

// The value a sum of `dof` squared unit normals exceeds with the probability a normal
// variable exceeds `z` SDs (Wilson–Hilferty). For a few degrees of freedom the sum is skewed,
// so "mean + z SDs" would be exceeded several times more often.
double chi_square_bound(double dof, double z);

}  // namespace shimmercal::calibration::best
