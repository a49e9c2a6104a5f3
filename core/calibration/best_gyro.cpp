#include "core/calibration/best_gyro.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <cmath>
#include <fmt/format.h>

#include "core/calibration/best_common.hpp"
#include "core/calibration/least_squares.hpp"
#include "core/calibration/turn_heading.hpp"

namespace shimmercal::calibration {
namespace {

using best::warning;

// Priors of the Shimmer procedure: how well users close a 360 deg turn and keep its axis on
// the named case axis (calibration.md §7.1: 2 deg closure, 0.5-3 deg tilt).
constexpr double kClosurePrior_deg = 2.0;
constexpr double kAxisPrior_rad = 1.0 * kRadPerDeg;
// Gravity directions are trusted to their noise plus this (accelerometer calibration residue).
constexpr double kGravityFloor_rad = 0.01 * kRadPerDeg;
constexpr double kGravityFloorDatasheet_rad = 0.3 * kRadPerDeg;
// A turn axis closer than this to the vertical hides its closure from gravity.
constexpr double kClosureObservableDeg = 20.0;
// A measured closure is applied when it exceeds this many of its SDs. The relative error of a
// closure measured through a calibrated / datasheet accelerometer (datasheet: gains about 2 %,
// axes 1 deg, offsets a few % of g; the simulated Shimmer3 shows up to 8 %).
constexpr double kClosureSignificance = 3.0;
constexpr double kCalibratedAccelRelativeError = 0.003;
constexpr double kDatasheetAccelRelativeError = 0.1;
constexpr double kTurnAngleTolerance_deg = 30.0;
constexpr double kWarnDrift_dps_per_s = 0.002;
constexpr double kWarnScalePct = 0.3;
constexpr double kWarnAxisDeg = 2.0;
// The magnetometer measures a turn's angle only when the field's part perpendicular to the
// turn axis is well above the noise (a turn about an axis near the field direction has none).
constexpr double kMaxMagNoisePct = 10.0;

// Where a Shimmer turn's closure error comes from (figure closure_source_rotate-<a>).
enum class ClosureSource { None = 0, Accelerometer = 1, Magnetometer = 2 };
const char* closure_source_name(ClosureSource s) {
  switch (s) {
    case ClosureSource::Accelerometer: return "accelerometer";
    case ClosureSource::Magnetometer: return "magnetometer";
    case ClosureSource::None: break;
  }
  return "none";
}

struct BiasSample {
  double t_s;
  Vec3 mean;      // counts
  Vec3 var_mean;  // variance of the mean, counts²
};

// The bias during the run: the weighted mean of the still stretches when they agree within
// their noise (every stretch then helps every turn, the long stationary step most), else
// piecewise linear through them, constant beyond the first and last (warm-up drift).
class BiasModel {
 public:
  explicit BiasModel(std::vector<BiasSample> s) : s_(std::move(s)) {
    std::sort(s_.begin(), s_.end(), [](const auto& a, const auto& b) { return a.t_s < b.t_s; });
    Vec3 sw = Vec3::Zero(), swy = Vec3::Zero();
    for (const auto& b : s_) {
      sw += b.var_mean.cwiseInverse();
      swy += b.mean.cwiseQuotient(b.var_mean);
    }
    if (s_.empty()) return;
    const Vec3 mean = swy.cwiseQuotient(sw);
    double chi2 = 0;
    for (const auto& b : s_) chi2 += (b.mean - mean).cwiseAbs2().cwiseQuotient(b.var_mean).sum();
    // Consistent with a constant: χ² within 3 SD of its expectation (3(n − 1) degrees of freedom).
    const double dof = 3.0 * double(s_.size() - 1);
    if (chi2 <= dof + 3.0 * std::sqrt(2.0 * dof)) constant_ = mean;
  }
  Vec3 at(double t) const {
    if (s_.empty()) return Vec3::Zero();
    if (constant_) return *constant_;
    if (t <= s_.front().t_s) return s_.front().mean;
    if (t >= s_.back().t_s) return s_.back().mean;
    const auto hi = std::upper_bound(s_.begin(), s_.end(), t, [](double x, const auto& b) { return x < b.t_s; });
    const auto lo = hi - 1;
    const double f = (t - lo->t_s) / std::max(hi->t_s - lo->t_s, 1e-9);
    return lo->mean + f * (hi->mean - lo->mean);
  }
  const std::vector<BiasSample>& samples() const { return s_; }

 private:
  std::vector<BiasSample> s_;
  std::optional<Vec3> constant_;
};

struct Transition {
  std::string label;
  std::vector<Vec3> v;        // bias-corrected counts x dt (counts s) per sample
  Vec3 w = Vec3::Zero();      // their sum
  bool has_gravity = false;
  Vec3 a0 = Vec3::Zero(), a1 = Vec3::Zero();  // unit gravity before / after
  double sigma_rad = 0;
  double noise_sigma_rad = 0;  // sigma_rad without the accelerometer calibration floor
  int shimmer_axis = -1;      // 0..2 for rotate-x|y|z
  bool closure_observable = false;
  // A Shimmer turn whose closure, as gravity measures it, is not significant: 360 deg is kept
  // (the Shimmer method's assumption) with this SD instead of the gravity residual.
  std::optional<double> closure_bound_deg;
  double closure_sd_deg = kClosurePrior_deg;  // of the closure as gravity measures it
  // Still windows around the turn (the magnetometer's heading before and after it).
  std::optional<TurnWindows> windows;
  const StepCapture* step = nullptr;
  double integral_sd_deg = 0;  // the bias estimate's noise integrated over the turn
  // The turn's angle as the magnetometer measures it, combined with the 360 deg prior by
  // inverse variance: the along-axis target of the fit and its SD (without integral_sd_deg).
  std::optional<TurnHeading> mag;
  std::optional<double> angle_target_deg, angle_target_sd_deg;
  bool mag_closure_insignificant = false;  // the magnetometer sees no closure beyond its noise
  ClosureSource source() const {
    if (closure_observable) return ClosureSource::Accelerometer;
    if (angle_target_deg) return ClosureSource::Magnetometer;
    return ClosureSource::None;
  }
  // For a full turn, gravity sees only the closure (to first order): a Shimmer turn's gravity
  // residual is used only when that is observable and significant. Otherwise it could only fit
  // noise, through the product of closure and axis tilt.
  bool gravity_in_fit() const { return has_gravity && !closure_bound_deg && (shimmer_axis < 0 || closure_observable); }
};

Mat3 right_jacobian(const Vec3& phi) {
  const double th = phi.norm();
  const Mat3 k = best::skew(phi);
  if (th < 1e-6) return Mat3::Identity() - 0.5 * k + k * k / 6.0;
  return Mat3::Identity() - (1 - std::cos(th)) / (th * th) * k + (th - std::sin(th)) / (th * th * th) * k * k;
}

// Integrated rotation of a transition for G (deg/s per count): the residual C(G)ᵀ a0 - a1 and
// its Jacobian with respect to G (row-major), by forward and backward passes.
void gravity_residual(const Mat3& g, const Transition& t, Vec3& r, Eigen::Matrix<double, 3, 9>& jac,
                      std::vector<Mat3>& e, std::vector<Mat3>& jr) {
  const std::size_t n = t.v.size();
  e.resize(n);
  jr.resize(n);
  Mat3 c = Mat3::Identity();
  for (std::size_t k = 0; k < n; ++k) {
    const Vec3 phi = g * t.v[k] * kRadPerDeg;
    e[k] = rotation_from_vector(phi);
    jr[k] = right_jacobian(phi);
    c = c * e[k];
  }
  const Vec3 ca = c.transpose() * t.a0;
  r = ca - t.a1;
  // C(G + dG) = C exp([η]), η = Σ_k P_kᵀ Jr(φ_k) dG v_k with P_k = E_{k+1}..E_n.
  Eigen::Matrix<double, 3, 9> d = Eigen::Matrix<double, 3, 9>::Zero();
  Mat3 p = Mat3::Identity();
  for (std::size_t k = n; k-- > 0;) {
    const Mat3 a = p.transpose() * jr[k];
    const Vec3 vk = t.v[k] * kRadPerDeg;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) d.col(3 * i + j) += a.col(i) * vk[j];
    p = e[k] * p;
  }
  jac = best::skew(ca) * d;
}

bool saturated(const Raw3& r, const std::optional<sensors::Chip>& chip) {
  if (chip && *chip == sensors::Chip::Shimmer2Gyro)
    return std::any_of(r.begin(), r.end(), [](int32_t v) { return v <= 0 || v >= 4095; });
  return std::any_of(r.begin(), r.end(), [](int32_t v) { return v <= -32768 || v >= 32767; });
}

Mat3 from_row_major(const Eigen::VectorXd& x) {
  Mat3 m;
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) m(i, j) = x[3 * i + j];
  return m;
}

}  // namespace

Result<Solution> solve_best_gyro(const CalibrationRun& run, const BestContext& ctx) {
  if (run.sensor != SensorKind::Gyro)
    return make_error("wrongSensor", "the gyroscope solver was given a run of another sensor");
  const auto ds = best::datasheet(run.device, SensorKind::Gyro);
  if (!ds)
    return make_error("unknownSensor", "no datasheet parameters for the gyroscope of this device",
                      "check the device's chips and range");
  std::vector<Warning> warnings;

  // Gravity reference; without an accelerometer the gyroscope alone tells still from moving.
  const auto ref = best::accel_reference(run, ctx, warnings);
  const SensorKind still_sensor = ref ? ref->sensor : SensorKind::Gyro;
  std::optional<Calibrator> accel_cal;
  if (ref) {
    auto c = Calibrator::create(ref->parameters);
    if (c) accel_cal = *c;
  }
  if (!ref)
    warnings.push_back(warning("noAccelerometer",
                               "no accelerometer streams in this run, so turn closure errors cannot be measured",
                               "enable an accelerometer during the gyroscope calibration"));
  const double gravity_floor = (ref && ref->source == "datasheet") ? kGravityFloorDatasheet_rad : kGravityFloor_rad;

  // 1. Still stretches and the bias model.
  const auto noise = best::static_step_noise(run, still_sensor);
  const auto poses = best::still_poses(run, still_sensor, noise, warnings);
  std::vector<BiasSample> bias_samples;
  for (const auto& sp : poses) {
    const auto st = best::stats_of(sp.step->of(SensorKind::Gyro), sp.interval.begin, sp.interval.end);
    if (st.n < 2) continue;
    bias_samples.push_back({0.5 * (st.t_begin_s + st.t_end_s), st.mean,
                            Vec3(st.variance.cwiseMax(Vec3::Constant(1.0 / 12.0)) / double(st.n))});
  }
  if (bias_samples.empty())
    return make_error("noStillInterval", "the device never held still, so the gyroscope offset is unknown",
                      "do the stationary step: leave the device untouched for 5 s");
  const BiasModel bias(bias_samples);

  // 2. Transitions per step.
  std::vector<Transition> transitions;
  std::size_t saturated_samples = 0;
  std::string saturated_step;
  for (const auto& step : run.steps) {
    const auto& gs = step.of(SensorKind::Gyro);
    if (gs.size() < 2) continue;
    std::vector<const best::StillPose*> sp;
    for (const auto& p : poses)
      if (p.step == &step) sp.push_back(&p);
    const bool shimmer_turn = step.step == "rotate-x" || step.step == "rotate-y" || step.step == "rotate-z";
    if (run.latest(step.step) != &step && shimmer_turn) continue;  // a re-done turn replaces the earlier
    auto make = [&](std::size_t begin, std::size_t end, const best::StillPose* before, const best::StillPose* after,
                    std::string label) {
      Transition t;
      t.label = std::move(label);
      t.step = &step;
      if (before && after)
        t.windows = TurnWindows{before->interval.t_begin_s, before->interval.t_end_s, after->interval.t_begin_s,
                                after->interval.t_end_s};
      for (std::size_t k = begin; k < end; ++k) {
        const double dt = k > 0 ? gs.t_s[k] - gs.t_s[k - 1] : 1.0 / run.device.rate_hz;
        const Vec3 v = (to_vec3(gs.raw[k]) - bias.at(gs.t_s[k])) * dt;
        t.v.push_back(v);
        t.w += v;
        if (saturated(gs.raw[k], run.device.chips.gyro)) {
          ++saturated_samples;
          saturated_step = step.step;
        }
      }
      if (before && after) {
        // The bias of a transition comes from the still stretches around it: its noise integrated
        // over the transition turns it by about (bias error x duration).
        const auto gb0 = best::stats_of(gs, before->interval.begin, before->interval.end);
        const auto gb1 = best::stats_of(gs, after->interval.begin, after->interval.end);
        const double bias_var_counts =
            0.5 * (gb0.variance.sum() / double(std::max<std::size_t>(gb0.n, 1)) +
                   gb1.variance.sum() / double(std::max<std::size_t>(gb1.n, 1))) / 3.0;
        const double duration = gs.t_s[std::min(end, gs.size() - 1)] - gs.t_s[begin];
        t.integral_sd_deg = std::sqrt(bias_var_counts) / ds->sensitivity.mean() * duration;
      }
      if (before && after && accel_cal) {
        const auto& as = step.of(still_sensor);
        const auto s0 = best::stats_of(as, before->interval.begin, before->interval.end);
        const auto s1 = best::stats_of(as, after->interval.begin, after->interval.end);
        const Vec3 g0 = accel_cal->apply(s0.mean), g1 = accel_cal->apply(s1.mean);
        if (g0.norm() > 0 && g1.norm() > 0 && s0.n > 1 && s1.n > 1) {
          t.has_gravity = true;
          t.a0 = g0.normalized();
          t.a1 = g1.normalized();
          // Direction noise of each mean: raw scatter / sqrt(n) through the calibration.
          const Mat3 minv = accel_cal->inverse_gain();
          auto dir_var = [&minv](const best::RangeStats& s, const Vec3& gv) {
            const Mat3 c = minv * Mat3(s.variance.cwiseMax(Vec3::Constant(1.0 / 12.0)).asDiagonal()) *
                           minv.transpose() / double(s.n);
            return c.trace() / (2.0 * gv.squaredNorm());
          };
          const double bias_rad = t.integral_sd_deg * kRadPerDeg;
          t.noise_sigma_rad = std::sqrt(dir_var(s0, g0) + dir_var(s1, g1) + 0.5 * bias_rad * bias_rad);
          t.sigma_rad = std::hypot(t.noise_sigma_rad, gravity_floor);
        }
      }
      transitions.push_back(std::move(t));
    };
    if (shimmer_turn) {
      const int axis = step.step.back() - 'x';
      if (sp.size() >= 2) make(sp.front()->interval.end, sp.back()->interval.begin, sp.front(), sp.back(), step.step);
      else {
        make(0, gs.size(), nullptr, nullptr, step.step);
        warnings.push_back(warning("noStillMargin",
                                   fmt::format("{} has no still moment before and after the turn, so its closure "
                                               "cannot be measured",
                                               step.step),
                                   fmt::format("redo {}: hold still for 1 s, turn, then hold still for 1 s", step.step)));
      }
      transitions.back().shimmer_axis = axis;
    } else {
      for (std::size_t i = 0; i + 1 < sp.size(); ++i)
        make(sp[i]->interval.end, sp[i + 1]->interval.begin, sp[i], sp[i + 1],
             fmt::format("{} at {:.1f} s", step.step, sp[i]->interval.t_end_s));
    }
  }
  if (saturated_samples > 0)
    return make_error("gyroSaturated",
                      fmt::format("{} gyroscope readings during {} are at the end of the range, so the turn "
                                  "cannot be integrated",
                                  saturated_samples, saturated_step),
                      fmt::format("redo {} more slowly (one turn in 4 s or more), or choose a larger range",
                                  saturated_step));

  // Shimmer turns: direction and size must be what the step says (datasheet calibration).
  const Mat3 g_ds = ds->gain_matrix().inverse();
  // The magnetometer, when it streams: datasheet parameters (the frame a circle is fitted in).
  const auto mag_datasheet = best::datasheet(run.device, SensorKind::Mag);
  const auto mag_limits = run.device.chips.mag ? sensors::sample_limits(SensorKind::Mag, *run.device.chips.mag)
                                               : sensors::SampleLimits{};
  Mat3 shimmer_w = Mat3::Zero();
  int shimmer_turns = 0;
  for (auto& t : transitions) {
    if (t.shimmer_axis < 0) continue;
    const Vec3 phi = g_ds * t.w;
    const double along = phi[t.shimmer_axis];
    if (std::abs(phi.norm() - 360.0) > kTurnAngleTolerance_deg || along < 0.9 * phi.norm())
      return make_error(
          "turnMismatch",
          fmt::format("{} measured a turn of {:.0f} deg about ({:.2f}, {:.2f}, {:.2f}); expected one full turn "
                      "clockwise about {}",
                      t.label, phi.norm(), phi.x() / phi.norm(), phi.y() / phi.norm(), phi.z() / phi.norm(),
                      t.label.substr(7)),
          fmt::format("redo {}: one full turn, clockwise when looking along the +{} axis", t.label,
                      t.label.substr(7)));
    shimmer_w.col(t.shimmer_axis) = t.w;
    ++shimmer_turns;
    if (t.has_gravity) {
      const Vec3 axis = (g_ds * t.w).normalized();
      const double tilt_from_vertical = angle_between_deg(axis, t.a0);
      t.closure_observable = std::min(tilt_from_vertical, 180.0 - tilt_from_vertical) > kClosureObservableDeg;
    }
    if (!t.closure_observable && mag_datasheet && t.windows && t.step) {
      // Gravity cannot see where this turn ended; the field's horizontal part can.
      t.mag = measure_turn_heading(t.step->of(SensorKind::Mag), *t.windows, *mag_datasheet, ctx.mag, mag_limits);
      if (t.mag && t.mag->noise_pct > kMaxMagNoisePct) t.mag.reset();
      if (t.mag && t.mag->disturbance) {
        warnings.push_back(warning(
            "magneticFieldDisturbed",
            fmt::format("{}: {}, so the magnetometer cannot tell where the turn ended; its closure is not measured "
                        "and its scale rests on a full 360 deg turn",
                        t.label, *t.mag->disturbance),
            fmt::format("move at least 1 m away from steel furniture, magnets and running electronics and redo {}, "
                        "or turn about a horizontal axis (rest the device on a wedge)",
                        t.label)));
      } else if (t.mag && std::abs(t.mag->angle_deg - 360.0) <= kTurnAngleTolerance_deg) {
        // As for gravity: a closure the magnetometer measures is applied when it is significant
        // against its SD (the heading's and the gyroscope integral's); otherwise 360 deg stands,
        // with the bound the magnetometer puts on it, so exact turns lose nothing to its noise.
        const double closure_deg = t.mag->angle_deg - 360.0;
        const double sd_deg = std::hypot(t.mag->sd_deg, t.integral_sd_deg);
        if (std::abs(closure_deg) > kClosureSignificance * sd_deg) {
          // Inverse-variance combination with the prior of a full turn.
          const double wp = 1.0 / (kClosurePrior_deg * kClosurePrior_deg);
          const double wm = 1.0 / (t.mag->sd_deg * t.mag->sd_deg);
          t.angle_target_deg = (360.0 * wp + t.mag->angle_deg * wm) / (wp + wm);
          t.angle_target_sd_deg = 1.0 / std::sqrt(wp + wm);
        } else {
          t.angle_target_deg = 360.0;
          t.angle_target_sd_deg = std::hypot(t.mag->sd_deg, closure_deg);
          t.mag_closure_insignificant = true;
        }
      }
    }
    if (!t.closure_observable && !t.angle_target_deg)
      warnings.push_back(warning(
          "closureUnobservable",
          fmt::format("{} turned about an axis within {:.0f} deg of the vertical, so its closure error cannot be "
                      "measured; its scale rests on a full 360 deg turn (about 0.5 % per 2 deg short or over)",
                      t.label, kClosureObservableDeg),
          "turn about a tilted or horizontal axis (rest the device on a wedge), or add turns between static poses "
          "(multi-pose)"));
  }
  std::size_t gravity_transitions = 0;
  for (const auto& t : transitions) gravity_transitions += t.has_gravity ? 1 : 0;
  if (transitions.empty())
    return make_error("noTurns", "the run has no turns, so the gyroscope's scale is unknown",
                      "do rotate-x, rotate-y and rotate-z, or a multi-pose step (turns between static poses)");

  // 3. Least squares in G. Start: the Shimmer closed form when all three turns exist.
  Mat3 g0 = g_ds;
  if (shimmer_turns == 3) {
    const Mat3 m_shimmer = shimmer_w / 360.0;
    const Eigen::FullPivLU<Mat3> lu(m_shimmer);
    if (lu.isInvertible()) g0 = lu.inverse();
  }
  Eigen::VectorXd x0(9);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) x0[3 * i + j] = g0(i, j);
  std::vector<Mat3> scratch_e, scratch_jr;
  auto normal_equations = [&](const Eigen::VectorXd& x, NormalEquations& ne) {
    const Mat3 g = from_row_major(x);
    Vec3 r;
    Eigen::Matrix<double, 3, 9> jac;
    for (const auto& t : transitions) {
      if (t.gravity_in_fit()) {
        gravity_residual(g, t, r, jac, scratch_e, scratch_jr);
        for (int c = 0; c < 3; ++c) ne.add(jac.row(c) / t.sigma_rad, r[c] / t.sigma_rad);
      }
      if (t.shimmer_axis >= 0) {
        const Vec3 phi = g * t.w;  // deg
        for (int c = 0; c < 3; ++c) {
          const bool along = c == t.shimmer_axis;
          const double sd = !along              ? 360.0 * kAxisPrior_rad
                            : t.angle_target_deg ? std::hypot(*t.angle_target_sd_deg, t.integral_sd_deg)
                                                 : t.closure_bound_deg.value_or(kClosurePrior_deg);
          const double target = along ? t.angle_target_deg.value_or(360.0) : 0.0;
          Eigen::Matrix<double, 1, 9> row = Eigen::Matrix<double, 1, 9>::Zero();
          for (int b = 0; b < 3; ++b) row[3 * c + b] = t.w[b] / sd;
          ne.add(row, (phi[c] - target) / sd);
        }
      }
    }
    if (!std::isfinite(ne.cost)) return false;
    ne.symmetrise();
    return true;
  };
  LeastSquaresOptions lso;
  lso.s2_floor = 1.0;
  lso.max_iterations = 30;
  // The problem's own normal equations fill the upper triangle through NormalEquations::add.
  auto fit = levenberg_marquardt(x0, normal_equations, "gyroscope fit", lso);
  if (!fit) return fit.error();
  // The closure of a Shimmer turn measured from gravity is applied only when it is significant
  // against its own uncertainty: the gravity directions' noise seen about the turn axis and the
  // accelerometer's calibration state (its gain and axis errors scale the measured closure).
  // Otherwise the Shimmer method's 360 deg stands, with the bound gravity puts on the closure.
  const double accel_relative_error =
      !ref ? 0.0 : (ref->source == "context" || ref->source == "related run") ? kCalibratedAccelRelativeError
                                                                              : kDatasheetAccelRelativeError;
  bool refit = false;
  for (auto& t : transitions) {
    if (t.shimmer_axis < 0 || !t.has_gravity || !t.closure_observable) continue;
    const Vec3 phi = from_row_major(fit->x) * t.w;
    const double closure_deg = phi.norm() - 360.0;
    const double sin_axis = std::max(phi.normalized().cross(t.a0).norm(), 1e-3);
    const double sd_deg = std::hypot(t.noise_sigma_rad * kDegPerRad / sin_axis, accel_relative_error * closure_deg);
    t.closure_sd_deg = sd_deg;
    if (std::abs(closure_deg) > kClosureSignificance * sd_deg) continue;
    t.closure_bound_deg = std::hypot(sd_deg, closure_deg);
    refit = true;
  }
  if (refit) {
    fit = levenberg_marquardt(x0, normal_equations, "gyroscope fit", lso);
    if (!fit) return fit.error();
  }
  if (fit->rank_deficient)
    return make_error("tooFewTurns", "the turns do not determine the gyroscope's gains and axes",
                      "do rotate-x, rotate-y and rotate-z, or 12 or more turns between static poses (multi-pose)");
  const Mat3 g_fit = from_row_major(fit->x);
  const Eigen::FullPivLU<Mat3> glu(g_fit);
  if (!glu.isInvertible() || !g_fit.allFinite())
    return make_error("degenerateData", "the gyroscope fit is singular", "repeat the turns");

  // Offset: bias at the end of the run; a weighted linear trend when it drifts.
  const auto& bs = bias.samples();
  const double t_end = bs.back().t_s;
  Vec3 offset = Vec3::Zero(), offset_var = Vec3::Zero(), drift = Vec3::Zero();
  for (int k = 0; k < 3; ++k) {
    double sw = 0, st = 0, sy = 0, stt = 0, sty = 0;
    for (const auto& b : bs) {
      const double w = 1.0 / b.var_mean[k];
      const double t = b.t_s - t_end;
      sw += w;
      st += w * t;
      sy += w * b.mean[k];
      stt += w * t * t;
      sty += w * t * b.mean[k];
    }
    const double det = sw * stt - st * st;
    double slope = 0, slope_var = 0;
    if (bs.size() >= 3 && det > 1e-12 * sw * stt) {
      slope = (sw * sty - st * sy) / det;
      slope_var = sw / det;
    }
    if (slope_var > 0 && std::abs(slope) > 3.0 * std::sqrt(slope_var)) {
      offset[k] = (sy - slope * st) / sw;  // intercept at t_end
      offset_var[k] = stt / det;
      drift[k] = slope;
    } else {
      offset[k] = sy / sw;
      offset_var[k] = 1.0 / sw;
    }
  }

  const Mat3 m_fit = glu.inverse();
  const CalibrationParameters params = from_gain_matrix(m_fit, offset);
  if (auto v = validate(params); !v) return v.error();
  auto to_params = [&offset](const Eigen::VectorXd& x) {
    const Mat3 g = from_row_major(x);
    return pack(from_gain_matrix(g.inverse(), offset));
  };
  Eigen::VectorXd step(9);
  const double gscale = g_fit.diagonal().cwiseAbs().maxCoeff();
  step.setConstant(1e-6 * gscale);
  ParameterCovariance cov = propagate(to_params, fit->x, fit->covariance, step);
  for (int k = 0; k < 3; ++k) cov(k, k) += offset_var[k];

  Solution sol;
  sol.sensor = SensorKind::Gyro;
  sol.method = Method::Best;
  sol.parameters = params;
  sol.output_unit = "deg/s";
  sol.uncertainty = uncertainty_from(cov);
  const auto pred = predict_gyro_errors(params, cov);
  sol.add_figure("predicted_scale_error_rms_pct", pred.scale_rms_pct, "%",
                 "predicted scale error of a turn about each case axis, RMS over the axes");
  sol.add_figure("predicted_axis_error_rms_deg", pred.axis_rms_deg, "deg",
                 "predicted direction error of the rate about each case axis, RMS over the axes");
  // Measured turn angles (with this calibration) and what gravity saw.
  for (const auto& t : transitions) {
    if (t.shimmer_axis < 0) continue;
    const double angle = (g_fit * t.w).norm();
    sol.add_figure(fmt::format("turn_{}_deg", t.label), angle, "deg",
                   fmt::format("angle turned during {} (360 is a perfect turn)", t.label));
    const ClosureSource source = t.source();
    sol.add_figure(fmt::format("closure_{}_deg", t.label), angle - 360.0, "deg",
                   t.closure_bound_deg
                       ? fmt::format("closure error of {}: gravity sees none beyond its noise ({:.3f} deg), so 360 "
                                     "deg is kept",
                                     t.label, *t.closure_bound_deg)
                   : t.closure_observable
                       ? fmt::format("closure error of {}, measured from gravity", t.label)
                   : t.angle_target_deg
                       ? fmt::format("closure error of {}, measured by the magnetometer ({}){}", t.label,
                                     t.mag->from_calibration ? "through its calibration" : "circle fitted to the turn",
                                     t.mag_closure_insignificant ? ": none beyond its noise, so 360 deg is kept" : "")
                       : fmt::format("closure error of {} (not observable: axis near vertical and no undisturbed "
                                     "magnetometer)",
                                     t.label));
    const double closure_sd = source == ClosureSource::Magnetometer
                                  ? std::hypot(*t.angle_target_sd_deg, t.integral_sd_deg)
                              : t.closure_bound_deg     ? *t.closure_bound_deg
                              : t.closure_observable    ? t.closure_sd_deg
                                                        : kClosurePrior_deg;
    sol.add_figure(fmt::format("closure_{}_sd_deg", t.label), closure_sd, "deg",
                   fmt::format("uncertainty (1 SD) of the closure error of {}{}", t.label,
                               source == ClosureSource::None ? " (the prior of a hand-made full turn)" : ""));
    sol.add_figure(fmt::format("closure_source_{}", t.label), double(int(source)), "",
                   fmt::format("what measured the closure of {}: {} (0 none, 1 accelerometer, 2 magnetometer)",
                               t.label, closure_source_name(source)));
    if (t.mag) {
      sol.add_figure(fmt::format("mag_turn_{}_deg", t.label), t.mag->angle_deg, "deg",
                     fmt::format("angle of {} from the magnetometer's unwrapped heading (SD {:.3f} deg)", t.label,
                                 t.mag->sd_deg));
      sol.add_figure(fmt::format("mag_through_calibration_{}", t.label), t.mag->from_calibration ? 1.0 : 0.0, "",
                     fmt::format("how the magnetometer measured {}: 1 through its calibration (the application's or "
                                 "the device's), 0 from a circle fitted to the turn itself",
                                 t.label));
      sol.add_figure(fmt::format("mag_circle_residual_{}_pct", t.label), t.mag->radius_residual_rms_pct, "%",
                     fmt::format("RMS distance of the field readings of {} from their circle, % of its radius "
                                 "(the noise is {:.2f} %)",
                                 t.label, t.mag->noise_pct));
    }
  }
  double grav_ss = 0;
  std::vector<Mat3> e, jr;
  for (const auto& t : transitions) {
    if (!t.has_gravity) continue;
    Vec3 r;
    Eigen::Matrix<double, 3, 9> jac;
    gravity_residual(g_fit, t, r, jac, e, jr);
    const double a = angle_between_deg(Vec3(r + t.a1), t.a1);
    grav_ss += a * a;
  }
  if (gravity_transitions > 0)
    sol.add_figure("gravity_residual_rms_deg", std::sqrt(grav_ss / double(gravity_transitions)), "deg",
                   "RMS angle between the gravity predicted by the integrated turns and the one measured");
  sol.add_figure("transition_count", double(transitions.size()), "", "turns used");
  sol.add_figure("gravity_transition_count", double(gravity_transitions), "", "turns referenced to gravity");
  sol.add_figure("still_interval_count", double(bs.size()), "", "still stretches giving a bias estimate");
  const double drift_dps = (m_fit.inverse() * drift).norm();
  sol.add_figure("bias_drift_dps_per_s", drift_dps, "deg/s/s", "drift of the gyroscope offset during the run");
  if (drift_dps > kWarnDrift_dps_per_s)
    warnings.push_back(warning("gyroDrift",
                               fmt::format("the gyroscope offset drifted by {:.4f} deg/s per s during the run; the "
                                           "offset given is the one at its end",
                                           drift_dps),
                               "let the device warm up for 10 minutes before calibrating, and re-estimate the offset "
                               "(stationary) before important recordings"));
  if (gravity_transitions == std::size_t(std::count_if(transitions.begin(), transitions.end(),
                                                        [](const Transition& t) { return t.shimmer_axis >= 0; })))
    warnings.push_back(warning("turnAxisAssumed",
                               fmt::format("the gyroscope axes rest on how straight the three turns were made "
                                           "(predicted axis error {:.1f} deg); turns held by hand, 3 deg off their "
                                           "axis, also cost about 0.3 % of scale",
                                           pred.axis_rms_deg),
                               "add a multi-pose step (12 or more turns of 90-180 deg between still poses): it "
                               "measures the axes to about 0.01 deg"));
  if (pred.scale_rms_pct > kWarnScalePct || pred.axis_rms_deg > kWarnAxisDeg)
    warnings.push_back(warning("poorAccuracy",
                               fmt::format("predicted scale error {:.2f} % RMS, axis error {:.2f} deg RMS",
                                           pred.scale_rms_pct, pred.axis_rms_deg),
                               "add a multi-pose step: 12 or more turns of 90-180 deg between still poses"));
  sol.warnings = std::move(warnings);
  return sol;
}

}  // namespace shimmercal::calibration
