#include "core/calibration/turn_heading.hpp"

#include "core/calibration/best_common.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <cmath>
#include <fmt/format.h>
#include <vector>

namespace shimmercal::calibration {
namespace {

using Vec2 = Eigen::Vector2d;
using Mat2 = Eigen::Matrix2d;

constexpr std::size_t kMinWindowReadings = 10;
constexpr std::size_t kMinTurnReadings = 30;
// "Beyond the noise": the readings' RMS distance from the circle may exceed the still
// windows' noise by this factor plus this much (sample timing, a slightly wobbling axis)
// before the field counts as disturbed. The RMS of 30+ readings is known to ±13 % or better.
constexpr double kResidualNoiseFactor = 1.5;
constexpr double kResidualAllowance = 0.002;
// The still windows before and after must agree within this many SDs of their means plus
// this much (relative to the radius).
constexpr double kWindowSds = 4.0;
constexpr double kWindowAllowance = 0.003;
// A field that changes during the turn changes slowly against the readings' noise: the
// residuals' means over consecutive stretches of the turn show it long before their RMS
// does. Bin means beyond the 4-SD tail of their noise plus this allowance are a disturbance.
constexpr int kResidualBins = 12;
constexpr double kBinSds = 4.0;
constexpr double kBinAllowance = 0.003;

double wrap_pi(double a) { return std::remainder(a, 2.0 * kPi); }

struct Window {
  std::vector<Vec2> s;   // normalised in-plane coordinates (unit circle)
  std::vector<double> z; // distance from the plane over the radius
  Vec2 mean = Vec2::Zero();
  double z_mean = 0;
  double var_tangential = 0, var_radial = 0, var_z = 0;  // per reading
};

void summarise(Window& w) {
  const double n = double(w.s.size());
  for (const auto& v : w.s) w.mean += v;
  w.mean /= n;
  for (double z : w.z) w.z_mean += z;
  w.z_mean /= n;
  const Vec2 u = w.mean.normalized();
  const Vec2 t(-u.y(), u.x());
  for (std::size_t i = 0; i < w.s.size(); ++i) {
    const Vec2 d = w.s[i] - w.mean;
    w.var_tangential += std::pow(d.dot(t), 2);
    w.var_radial += std::pow(d.dot(u), 2);
    w.var_z += std::pow(w.z[i] - w.z_mean, 2);
  }
  w.var_tangential /= n - 1;
  w.var_radial /= n - 1;
  w.var_z /= n - 1;
}

// The in-plane map of a turn's readings to the unit circle: s = shape (q - centre).
struct CircleMap {
  Vec2 centre = Vec2::Zero();
  Mat2 shape = Mat2::Identity();
  double radius = 1;  // of the circle before normalisation (geometric mean of the axes)
};

// Ellipse through the turn's in-plane readings (algebraic fit of a x² + b xy + c y² + d x + e y = 1;
// the readings are centred on their mean, so the conic does not pass through the origin).
std::optional<CircleMap> fit_ellipse(const std::vector<Vec2>& q) {
  Eigen::Matrix<double, 5, 5> ata = Eigen::Matrix<double, 5, 5>::Zero();
  Eigen::Matrix<double, 5, 1> atb = Eigen::Matrix<double, 5, 1>::Zero();
  for (const auto& p : q) {
    Eigen::Matrix<double, 5, 1> row;
    row << p.x() * p.x(), p.x() * p.y(), p.y() * p.y(), p.x(), p.y();
    ata += row * row.transpose();
    atb += row;
  }
  const Eigen::LDLT<Eigen::Matrix<double, 5, 5>> ldlt(ata);
  if (ldlt.info() != Eigen::Success) return std::nullopt;
  const Eigen::Matrix<double, 5, 1> x = ldlt.solve(atb);
  if (!x.allFinite()) return std::nullopt;
  Mat2 a;
  a << x[0], 0.5 * x[1], 0.5 * x[1], x[2];
  const Eigen::SelfAdjointEigenSolver<Mat2> es(a);
  if (es.eigenvalues().minCoeff() <= 0) return std::nullopt;  // not an ellipse
  CircleMap m;
  m.centre = -0.5 * a.inverse() * Vec2(x[3], x[4]);
  const double k = 1.0 + m.centre.dot(a * m.centre);
  if (k <= 0) return std::nullopt;
  const Vec2 ev = es.eigenvalues() / k;
  m.shape = es.eigenvectors() * ev.cwiseSqrt().asDiagonal() * es.eigenvectors().transpose();
  m.radius = 1.0 / std::sqrt(std::sqrt(ev[0] * ev[1]));
  return m;
}

struct Measured {
  TurnHeading heading;
  bool fits = false;  // residuals within the noise
};

// `centre_sd`: the SD, over the radius, of where the circle's centre is put by anything but the
// readings' own fit (0 when the map's centre was fitted to them); the circle may sit that far
// from the map's centre, as a once-round swing of the radial residuals, without a disturbance.
Measured measure(const std::vector<Vec2>& q_before, const std::vector<Vec2>& q_turn, const std::vector<Vec2>& q_after,
                 const std::vector<double>& z_before, const std::vector<double>& z_turn,
                 const std::vector<double>& z_after, const CircleMap& map, double centre_sd = 0.0) {
  Measured out;
  TurnHeading& h = out.heading;
  auto window = [&map](const std::vector<Vec2>& q, const std::vector<double>& z) {
    Window w;
    for (std::size_t i = 0; i < q.size(); ++i) {
      w.s.push_back(map.shape * (q[i] - map.centre));
      w.z.push_back(z[i] / map.radius);
    }
    summarise(w);
    return w;
  };
  const Window before = window(q_before, z_before), after = window(q_after, z_after);
  // Residuals of the turn's readings about the circle and its plane.
  std::vector<Vec2> s;
  std::vector<double> radial;
  double rr = 0, zm = 0, zz = 0;
  for (std::size_t i = 0; i < q_turn.size(); ++i) {
    s.push_back(map.shape * (q_turn[i] - map.centre));
    radial.push_back(s.back().norm() - 1.0);
    rr += radial.back() * radial.back();
    zm += z_turn[i] / map.radius;
  }
  const double n = double(q_turn.size());
  zm /= n;
  for (double z : z_turn) zz += std::pow(z / map.radius - zm, 2);
  // RMS of the residuals' means over kResidualBins consecutive stretches of the turn.
  auto binned_rms = [&q_turn](auto residual) {
    const std::size_t total = q_turn.size();
    double ss = 0;
    for (int b = 0; b < kResidualBins; ++b) {
      const std::size_t i0 = total * std::size_t(b) / kResidualBins, i1 = total * std::size_t(b + 1) / kResidualBins;
      double m = 0;
      for (std::size_t i = i0; i < i1; ++i) m += residual(i);
      ss += std::pow(m / double(std::max<std::size_t>(i1 - i0, 1)), 2);
    }
    return std::sqrt(ss / kResidualBins);
  };
  const double radial_binned = binned_rms([&radial](std::size_t i) { return radial[i]; });
  const double axial_binned = binned_rms([&](std::size_t i) { return z_turn[i] / map.radius - zm; });
  const double bin_factor = std::sqrt(best::chi_square_bound(kResidualBins, kBinSds) / kResidualBins) /
                            std::sqrt(n / kResidualBins);
  const double radius_rms = std::sqrt(rr / n), axial_rms = std::sqrt(zz / n);
  const double radial_noise = std::sqrt(0.5 * (before.var_radial + after.var_radial));
  const double tangential_noise = std::sqrt(0.5 * (before.var_tangential + after.var_tangential));
  const double axial_noise = std::sqrt(0.5 * (before.var_z + after.var_z));
  const double in_plane_noise = std::hypot(radial_noise, tangential_noise) / std::sqrt(2.0);
  h.radius_residual_rms_pct = 100.0 * radius_rms;
  h.axial_residual_rms_pct = 100.0 * axial_rms;
  h.noise_pct = 100.0 * in_plane_noise;
  h.horizontal_field_counts = map.radius;

  // Unwrapped heading: from the mean before, through every reading of the turn, to the mean after.
  auto heading = [](const Vec2& v) { return std::atan2(v.y(), v.x()); };
  double previous = heading(before.mean), total = 0;
  for (const auto& v : s) {
    const double a = heading(v);
    total += wrap_pi(a - previous);
    previous = a;
  }
  total += wrap_pi(heading(after.mean) - previous);
  h.angle_deg = std::abs(total) * kDegPerRad;
  // SD: each window's heading noise over its readings, and the circle fit's (its centre and
  // shape errors turn a heading difference Δ by about their relative size times Δ).
  const double closure_rad = std::remainder(total, 2.0 * kPi);
  const double fit_relative = radius_rms * std::sqrt(2.0 / n);
  const double var_rad = before.var_tangential / double(before.s.size()) +
                         after.var_tangential / double(after.s.size()) +
                         5.0 * std::pow(fit_relative * closure_rad, 2);
  h.sd_deg = std::sqrt(var_rad) * kDegPerRad;

  const double centre_allowance = kBinSds * centre_sd;
  const bool radius_off =
      radius_rms > kResidualNoiseFactor * in_plane_noise + kResidualAllowance + centre_allowance ||
      radial_binned > bin_factor * radial_noise + kBinAllowance + centre_allowance;
  const bool axial_off = axial_rms > kResidualNoiseFactor * axial_noise + kResidualAllowance ||
                         axial_binned > bin_factor * axial_noise + kBinAllowance;
  out.fits = !radius_off && !axial_off;
  if (radius_off)
    h.disturbance = fmt::format("the field's strength varied by {:.1f} % during the turn (noise {:.1f} % per reading)",
                                100.0 * std::max(radius_rms - in_plane_noise, radial_binned), 100.0 * in_plane_noise);
  else if (axial_off)
    h.disturbance = fmt::format("the field's dip varied by {:.2f} deg during the turn (noise {:.2f} deg per reading)",
                                std::max(axial_rms - axial_noise, axial_binned) * kDegPerRad,
                                axial_noise * kDegPerRad);
  const double radius_change = before.mean.norm() - after.mean.norm();
  const double radius_change_sd = radial_noise * std::sqrt(1.0 / double(before.s.size()) + 1.0 / double(after.s.size()));
  const double z_change = before.z_mean - after.z_mean;
  const double z_change_sd = axial_noise * std::sqrt(1.0 / double(before.s.size()) + 1.0 / double(after.s.size()));
  if (!h.disturbance && std::abs(radius_change) > kWindowSds * radius_change_sd + kWindowAllowance)
    h.disturbance = fmt::format("the field's strength changed by {:.1f} % between the still moments before and "
                                "after the turn",
                                100.0 * std::abs(radius_change));
  if (!h.disturbance && std::abs(z_change) > kWindowSds * z_change_sd + kWindowAllowance)
    h.disturbance = fmt::format("the field's dip changed by {:.2f} deg between the still moments before and after "
                                "the turn",
                                std::abs(z_change) * kDegPerRad);
  return out;
}

}  // namespace

std::optional<TurnHeading> measure_turn_heading(const SensorSeries& mag, const TurnWindows& w,
                                                const CalibrationParameters& datasheet,
                                                const std::optional<CalibrationParameters>& calibration,
                                                const sensors::SampleLimits& limits) {
  const auto ds = Calibrator::create(datasheet);
  if (!ds) return std::nullopt;
  std::optional<Calibrator> cal;
  if (calibration)
    if (auto c = Calibrator::create(*calibration)) cal = *c;
  // Readings of the three ranges, in the frame of one calibrator.
  auto collect = [&](const Calibrator& c, double t0, double t1, bool open) {
    std::vector<Vec3> p;
    for (std::size_t i = 0; i < mag.size(); ++i) {
      const double t = mag.t_s[i];
      const bool inside = open ? (t > t0 && t < t1) : (t >= t0 && t <= t1);
      if (!inside || limits.overflowed(mag.raw[i])) continue;
      p.push_back(c.apply(to_vec3(mag.raw[i])));
    }
    return p;
  };
  struct Frame {
    std::vector<Vec2> qb, qt, qa;
    std::vector<double> zb, zt, za;
    Vec3 origin_in_plane = Vec3::Zero();  // (e1·(0 - μ), e2·(0 - μ), n·(0 - μ))
    // Variance (rad²) of the fitted plane's tilt towards e1 and towards e2: the readings' noise
    // off the plane over their spread along each direction.
    double tilt_var_e1 = 0, tilt_var_e2 = 0;
  };
  auto frame_of = [&](const Calibrator& c) -> std::optional<Frame> {
    const auto pb = collect(c, w.before_begin_s, w.before_end_s, false);
    const auto pt = collect(c, w.before_end_s, w.after_begin_s, true);
    const auto pa = collect(c, w.after_begin_s, w.after_end_s, false);
    if (pb.size() < kMinWindowReadings || pa.size() < kMinWindowReadings || pt.size() < kMinTurnReadings)
      return std::nullopt;
    // The plane of the turn: the turn's readings' two directions of largest spread.
    Vec3 mu = Vec3::Zero();
    for (const auto& p : pt) mu += p;
    mu /= double(pt.size());
    Mat3 cov = Mat3::Zero();
    for (const auto& p : pt) cov += (p - mu) * (p - mu).transpose();
    const Eigen::SelfAdjointEigenSolver<Mat3> es(cov);
    const Vec3 n = es.eigenvectors().col(0), e1 = es.eigenvectors().col(2), e2 = n.cross(e1);
    Frame f;
    auto put = [&](const std::vector<Vec3>& ps, std::vector<Vec2>& q, std::vector<double>& z) {
      for (const auto& p : ps) {
        q.emplace_back(e1.dot(p - mu), e2.dot(p - mu));
        z.push_back(n.dot(p - mu));
      }
    };
    put(pb, f.qb, f.zb);
    put(pt, f.qt, f.zt);
    put(pa, f.qa, f.za);
    f.origin_in_plane = Vec3(-e1.dot(mu), -e2.dot(mu), -n.dot(mu));
    const double off_plane_var = es.eigenvalues()[0] / double(pt.size());
    f.tilt_var_e1 = off_plane_var / std::max(es.eigenvalues()[2], 1e-300);
    f.tilt_var_e2 = off_plane_var / std::max(es.eigenvalues()[1], 1e-300);
    return f;
  };

  // Through the calibration: the circle's centre is where the turn axis (through the origin of
  // the calibrated field) meets the plane. Used when the turn's readings agree with it.
  if (cal) {
    if (auto f = frame_of(*cal)) {
      CircleMap m;
      m.centre = f->origin_in_plane.head<2>();
      double r = 0;
      for (const auto& q : f->qt) r += (q - m.centre).norm();
      m.radius = r / double(f->qt.size());
      m.shape = Mat2::Identity() / m.radius;
      // The centre is where the axis through the calibrated origin meets the plane, so it moves
      // with the plane's fitted tilt times the plane's distance from the origin: with the field's
      // dip (its vertical part is 2.4 times the horizontal at 67 deg) a tilt well inside the noise
      // puts the centre 0.5 % of the radius off and would count as a disturbance. A centre that far
      // off moves the heading difference across a turn that closes within 2 deg by 0.5 % of 2 deg.
      const double centre_sd = std::abs(f->origin_in_plane.z()) / m.radius *
                               std::sqrt(0.5 * (f->tilt_var_e1 + f->tilt_var_e2));
      auto got = measure(f->qb, f->qt, f->qa, f->zb, f->zt, f->za, m, centre_sd);
      if (got.fits) {
        got.heading.from_calibration = true;
        // The radius in datasheet counts, for messages: |K| of the calibration over its radius.
        got.heading.horizontal_field_counts = m.radius * calibration->sensitivity.mean();
        return got.heading;
      }
    }
  }
  // From the turn itself: the ellipse the datasheet-scaled readings trace.
  auto f = frame_of(*ds);
  if (!f) return std::nullopt;
  const auto m = fit_ellipse(f->qt);
  if (!m) return std::nullopt;
  auto got = measure(f->qb, f->qt, f->qa, f->zb, f->zt, f->za, *m);
  got.heading.horizontal_field_counts = m->radius * datasheet.sensitivity.mean();
  return got.heading;
}

}  // namespace shimmercal::calibration
