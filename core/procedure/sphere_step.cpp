#include "core/procedure/sphere_step.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <fmt/ranges.h>
#include <vector>

#include "core/calibration/errors.hpp"
#include "core/calibration/field_sphere.hpp"
#include "core/calibration/shimmer.hpp"
#include "core/procedure/step_support.hpp"

namespace shimmercal::procedure {
namespace {

namespace codes = calibration::codes;
using calibration::SphereCoverage;

constexpr std::string_view kStep = "rotate-xyz";
constexpr std::size_t kMinReadings = 50;       // as the solvers
constexpr double kPoleGapWarningDeg = 45.0;    // as the best solver's poleGap warning
constexpr double kDipAccelTolerance = 0.05;    // |a| within 5 % of its median: not accelerating
// Auto-end needs every axis explored this far (the Shimmer solver refuses below
// kMinSpanRatio; the margin covers readings it leaves out that the step keeps).
constexpr double kAutoEndSpanRatio = calibration::kMinSpanRatio * 1.2;
// A rotation through the sphere takes every axis through +-|B|, and the geomagnetic field is
// 0.22 Ga or more everywhere: an axis whose half range stays below this (datasheet gain) was
// hardly turned through, however the map looks (a sphere fitted to the noise of a device at
// rest "covers" the whole sphere).
constexpr double kMinFieldSpanGauss = 0.15;

double median(std::vector<double> v) {
  auto mid = v.begin() + std::ptrdiff_t(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  return *mid;
}

class SphereStep final : public StepRunner {
 public:
  void begin(std::span<const ImuSample>, const StepContext& ctx) override {
    if (auto ds = calibration::datasheet_for(ctx.device, SensorKind::Mag)) {
      shape_ = ds->defaults();
      limits_ = ds->limits;
    } else {
      datasheet_known_ = false;  // raw axes: shape of a unit sphere
    }
    if (ctx.stillness_accel) gravity_ = datasheet_calibrator(ctx.device, *ctx.stillness_accel);
  }

  std::string instruction() const override {
    return "turn the device slowly through every orientation: on each side, upside down, pointing up and down, "
           "until the sphere is covered";
  }

  StepOutcome feed(const ImuSample& s, const StepContext& ctx) override {
    if (!t_begin_s_) {
      t_begin_s_ = s.t_s;
      last_fit_s_ = s.t_s;
    }
    t_s_ = s.t_s;
    const auto& mag = s.of(SensorKind::Mag);
    if (!mag) return not_streaming(SensorKind::Mag, kStep);
    capture_.push(s);
    if (limits_ && limits_->overflowed(*mag)) {
      ++overflow_;
    } else {
      const Vec3 v = to_vec3(*mag);
      if (readings_.empty()) extremes_.min = extremes_.max = v;
      extremes_.min = extremes_.min.cwiseMin(v);
      extremes_.max = extremes_.max.cwiseMax(v);
      readings_.push_back(v);
      if (gravity_ && ctx.stillness_accel)
        if (const auto& a = s.of(*ctx.stillness_accel)) gravity_at_.push_back({readings_.size() - 1, gravity_->apply(*a)});
    }
    const auto& o = ctx.options;
    if (s.t_s - last_fit_s_ >= o.refit_interval_s) {
      refit(ctx);
      last_fit_s_ = s.t_s;
    }
    if (o.auto_end && target_met(ctx)) return finish(ctx);
    if (s.t_s - *t_begin_s_ > o.rotation_timeout_s) return step_timeout(kStep, o.rotation_timeout_s);
    return {};
  }

  StepOutcome end(const StepContext& ctx) override {
    refit(ctx);
    return finish(ctx);
  }

  StepStatus status(const StepContext& ctx) const override {
    StepStatus st;
    const auto& o = ctx.options;
    if (overflow_ > 0) {
      st.message = "magnetometer readings overflow: increase the magnetometer range";
    } else if (!coverage_) {
      st.message = "turn the device slowly through every orientation";
    } else if (!field_explored()) {
      st.message = "turn the device: the magnetometer readings have hardly changed yet";
    } else if (coverage_->covered_pct() >= o.coverage_target_pct && missing_.empty() &&
               spans().ratio() < kAutoEndSpanRatio) {
      st.message = fmt::format("keep turning: the {} axis has hardly been turned through", "xyz"[spans().weakest]);
    } else if (coverage_->covered_pct() >= o.coverage_target_pct && missing_.empty()) {
      st.message = o.auto_end ? "coverage reached: keep turning a little longer" : "coverage reached: end the step";
    } else {
      st.message = "keep turning: some orientations are still missing";
    }
    st.live.overflow_samples = overflow_;
    if (coverage_) {
      st.fraction = coverage_->covered_pct() / o.coverage_target_pct;
      st.live.coverage_pct = coverage_->covered_pct();
      st.live.coverage_bins.reserve(SphereCoverage::kBins);
      for (int b = 0; b < SphereCoverage::kBins; ++b) st.live.coverage_bins.push_back(coverage_->count(b));
      st.live.pole_gap_deg = coverage_->pole_gap_deg();
      st.live.missing_regions = missing_;
      st.live.fit_error_pct = fit_error_pct_;
    }
    return st;
  }

 private:
  void refit(const StepContext& ctx) {
    if (readings_.size() < kMinReadings) return;
    auto sphere = calibration::fit_field_sphere(readings_, shape_);
    if (!sphere) {
      coverage_.reset();
      missing_.clear();
      return;
    }
    coverage_ = calibration::field_coverage(readings_, *sphere);
    double sum_sq = 0;
    for (const Vec3& u : readings_) sum_sq += std::pow(sphere->direction(u).norm() - 1.0, 2);
    fit_error_pct_ = std::sqrt(sum_sq / double(readings_.size())) * 100.0;
    // Dip: the field's angle below the horizon against gravity, where the device was not
    // accelerating (|a| close to its median: datasheet values may be 10 % off g); the median
    // is robust to the rest.
    std::vector<double> norms;
    norms.reserve(gravity_at_.size());
    for (const auto& ia : gravity_at_) norms.push_back(ia.second.norm());
    if (norms.size() >= kMinReadings) {
      const double g = median(norms);
      std::vector<double> dips;
      dips.reserve(gravity_at_.size());
      for (const auto& [i, a] : gravity_at_)
        if (std::abs(a.norm() / g - 1.0) < kDipAccelTolerance)
          dips.push_back(angle_between_deg(a, sphere->direction(readings_[i])) - 90.0);
      if (dips.size() >= kMinReadings) dip_deg_ = median(dips);
    }
    missing_ = missing(ctx.options.pole_gap_target_deg);
  }

  bool target_met(const StepContext& ctx) const {
    const auto& o = ctx.options;
    return coverage_ && t_s_ - *t_begin_s_ >= o.min_rotation_s && coverage_->covered_pct() >= o.coverage_target_pct &&
           missing_.empty() && spans().ratio() >= kAutoEndSpanRatio && field_explored();
  }

  // Every axis turned through a good part of the field (datasheet gain; without a datasheet
  // the units are unknown and the relative spans alone judge).
  bool field_explored() const {
    const auto e = spans();
    return !datasheet_known_ || e.span[e.weakest] >= kMinFieldSpanGauss;
  }

  calibration::ExploredSpans spans() const {
    return calibration::explored_spans(extremes_, datasheet_known_ ? &shape_.sensitivity : nullptr);
  }

  std::vector<std::string> missing(double gap_deg) const {
    std::vector<std::string> out;
    if (!coverage_) return out;
    for (int p = 0; p < 6; ++p)
      if (coverage_->pole_gap_deg()[std::size_t(p)] > gap_deg) out.push_back(describe_pole_gap(p, dip_deg_));
    return out;
  }

  StepOutcome finish(const StepContext& ctx) {
    const auto& o = ctx.options;
    const std::size_t total = readings_.size() + overflow_;
    if (readings_.size() < kMinReadings) {
      if (overflow_ > 0)
        return make_error(codes::kMagOverflow,
                          fmt::format("{} of {} magnetometer readings overflowed (-4096): the field is beyond the "
                                      "range",
                                      overflow_, total),
                          "increase the magnetometer range and begin rotate-xyz again");
      return make_error(codes::kInsufficientData,
                        fmt::format("rotate-xyz has {} magnetometer readings; at least {} are needed", total,
                                    kMinReadings),
                        "turn the device for 30 s or more before ending the step");
    }
    if (const auto e = spans(); datasheet_known_ && e.span[e.largest] < kMinFieldSpanGauss)
      return make_error(codes::kPoorCoverage,
                        fmt::format("the magnetometer readings hardly changed during rotate-xyz (at most {:.2f} Ga on "
                                    "any axis, the Earth's field is 0.22 Ga or more): the device did not turn",
                                    e.span[e.largest]),
                        "begin rotate-xyz again and turn the device through every orientation, upside down and on "
                        "each side, slowly, for 30 s or more");
    if (!coverage_)
      return make_error(codes::kPoorCoverage,
                        "the magnetometer readings do not span a sphere (the device hardly turned)",
                        "turn the device through every orientation, upside down and on each side");
    const double covered = coverage_->covered_pct();
    const auto regions = missing(kPoleGapWarningDeg);
    if (covered < o.coverage_minimum_pct)
      return make_error(
          codes::kPoorCoverage,
          fmt::format("the rotation covered {:.0f} % of the sphere of field directions, too little to calibrate "
                      "(turning about one axis, e.g. on a table, covers a ring){}",
                      covered, regions.empty() ? "" : fmt::format("; never {}", fmt::join(regions, ", "))),
          "turn the device upside down and onto each side as well, slowly, for 30 s or more");

    // The coverage map comes from a sphere fitted to the readings; on a ring (a rotation
    // about one axis) that fit is undetermined along the axis and the map may look fuller
    // than it is. The explored extremes tell.
    if (const auto e = spans(); e.ratio() < calibration::kMinSpanRatio)
      return make_error(codes::kPoorCoverage,
                        fmt::format("the rotation explored the {} axis only {:.0f} % as far as the {} axis, too little "
                                    "to calibrate (turning about one axis, e.g. on a table, covers a ring)",
                                    "xyz"[e.weakest], e.ratio() * 100.0, "xyz"[e.largest]),
                        "turn the device upside down and onto each side as well, slowly, for 30 s or more");

    StepResult r;
    auto& s = r.summary;
    const auto& mag = capture_.of(SensorKind::Mag);
    s.t_begin_s = mag.t_s.front();
    s.t_end_s = mag.t_s.back();
    s.samples = mag.size();
    s.figures.push_back({"coverage_pct", covered, "%", "share of 100 equal-area sphere regions the field visited"});
    s.figures.push_back({"coverage_gap_score", coverage_->gap_score(), "",
                         "empty regions + 0.2 x regions with one reading (0 is perfect)"});
    for (int p = 0; p < 6; ++p)
      s.figures.push_back({fmt::format("pole_gap_{}_deg", calibration::pole_name(p)),
                           coverage_->pole_gap_deg()[std::size_t(p)], "deg",
                           fmt::format("closest approach of the field to the case {} axis", calibration::pole_name(p))});
    s.figures.push_back({"fit_error_pct", fit_error_pct_, "%",
                         "RMS |m| misfit of a sphere with datasheet gains (not a quality measure on its own)"});
    s.figures.push_back({"axis_span_ratio", spans().ratio(), "",
                         "least explored axis over the most explored one, in field units (1 is even)"});
    s.figures.push_back({"overflow_samples", double(overflow_), "", "readings left out because an axis overflowed"});
    s.figures.push_back({"duration_s", s.t_end_s - s.t_begin_s, "s", "length of the rotation"});
    if (dip_deg_) s.figures.push_back({"dip_deg", *dip_deg_, "deg", "field inclination below the horizon (datasheet)"});
    if (overflow_ > 0)
      s.warnings.push_back({codes::kMagOverflow,
                            fmt::format("{} of {} magnetometer readings overflowed (-4096) and were left out", overflow_,
                                        total),
                            "increase the magnetometer range and repeat rotate-xyz"});
    if (covered < o.coverage_target_pct)
      s.warnings.push_back({codes::kPoorCoverage,
                            fmt::format("the rotation covered {:.0f} % of the sphere (target {:.0f} %): the best method "
                                        "will fit fewer parameters",
                                        covered, o.coverage_target_pct),
                            "turn through the missing orientations and repeat rotate-xyz"});
    if (!regions.empty())
      s.warnings.push_back({codes::kPoleGap,
                            fmt::format("the field never came within {:.0f} deg of some axes: {}", kPoleGapWarningDeg,
                                        fmt::join(regions, ", ")),
                            "repeat rotate-xyz and include those orientations"});
    if (!datasheet_known_) s.warnings.push_back(calibration::datasheet_unknown_warning(ctx.device, SensorKind::Mag));
    s.message = fmt::format("rotate-xyz: {:.0f} % of the sphere covered in {:.0f} s", covered, s.t_end_s - s.t_begin_s);
    r.capture = std::move(capture_);
    return r;
  }

  calibration::CalibrationParameters shape_;  // datasheet (or unit) gains
  calibration::MinMaxSphere extremes_;         // of the usable readings
  bool datasheet_known_ = true;
  std::optional<sensors::SampleLimits> limits_;
  std::optional<calibration::Calibrator> gravity_;
  std::vector<Vec3> readings_;                         // usable magnetometer readings
  std::vector<std::pair<std::size_t, Vec3>> gravity_at_;  // reading index, datasheet gravity
  std::size_t overflow_ = 0;
  std::optional<SphereCoverage> coverage_;
  double fit_error_pct_ = 0;
  std::optional<double> dip_deg_;
  std::vector<std::string> missing_;  // regions beyond the pole-gap target, in words
  std::optional<double> t_begin_s_;
  double t_s_ = 0, last_fit_s_ = 0;
  calibration::StepCapture capture_;
};

}  // namespace

std::string describe_pole_gap(int pole, std::optional<double> dip_deg) {
  const char axis = "xyz"[pole / 2];
  const bool positive = pole % 2 == 0;
  // The field along +a means the case's +a axis points along the field.
  if (dip_deg && std::abs(*dip_deg) >= 45.0) {
    const bool down = positive == (*dip_deg > 0);
    if (axis == 'z' && down) return "upside down (z axis pointing down)";
    return fmt::format("{} axis pointing {}", axis, down ? "down" : "up");
  }
  if (dip_deg) return fmt::format("{} axis pointing to magnetic {}", axis, positive ? "north" : "south");
  return fmt::format("{} axis {} the magnetic field", axis, positive ? "along" : "against");
}

std::unique_ptr<StepRunner> make_sphere_step() { return std::make_unique<SphereStep>(); }

}  // namespace shimmercal::procedure
