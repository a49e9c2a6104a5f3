#include "core/protocol/device_representation.hpp"

#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <cmath>
#include <fmt/format.h>
#include <limits>
#include <vector>

#include "core/calibration/errors.hpp"
#include "core/calibration/uncertainty.hpp"
#include "core/protocol/calibration_block.hpp"

namespace shimmercal::protocol {
namespace {

using sensors::SensorKind;

constexpr int kStorageDirections = 2000;
// The int8 alignment field holds -128..127 hundredths; the int16 sensitivity field 1..32767
// (0 and -1 mean "unset", and sensitivities are positive: the sign lives in the alignment).
constexpr int kAlignmentMin = -128;
constexpr int kAlignmentMax = 127;
constexpr int kWireMax = 32767;
constexpr int kMaxDescentSweeps = 100;

const std::vector<Vec3>& storage_directions() {
  static const std::vector<Vec3> d = calibration::fibonacci_sphere(kStorageDirections);
  return d;
}

// A point of the device's lattice, as the integers of the block.
struct LatticePoint {
  std::array<int, 3> offset{};                      // counts
  std::array<int, 3> sensitivity{};                 // wire value: sensitivity x wire scale
  std::array<std::array<int, 3>, 3> alignment{};    // hundredths
};

CalibrationParameters parameters_of(const LatticePoint& p, double wire_scale) {
  CalibrationParameters out;
  for (int i = 0; i < 3; ++i) {
    out.offset[i] = p.offset[std::size_t(i)];
    out.sensitivity[i] = p.sensitivity[std::size_t(i)] / wire_scale;  // as decode_calibration_block
    for (int j = 0; j < 3; ++j) out.alignment(i, j) = p.alignment[std::size_t(i)][std::size_t(j)] / 100.0;
  }
  return out;
}

// The analytic objective over the sphere. With M, b solved and M', b' stored, a physical x
// (raw u = M x + b) calibrates to c' = M'^-1 (u - b'), so c' - x = A x + beta |x| with
// A = M'^-1 M - I and beta = M'^-1 (b - b') / |x|. For x uniform on the sphere of radius |x|,
// relative to |x|: E|A x^ + beta|^2 = ||A||_F^2 / 3 + |beta|^2 (exactly, E x^ = 0,
// E x^ x^T = I/3); the magnitude part x^T (A x^ + beta) = x^T S x^ + beta.x^ (S = sym A, to
// first order) has E = (2 tr S^2 + (tr S)^2) / 15 + |beta|^2 / 3 (E x_i^4 = 1/5,
// E x_i^2 x_j^2 = 1/15). The objective is the magnitude part plus `direction_weight` times the
// rest (the direction part).
class Objective {
 public:
  Objective(const CalibrationParameters& solved, double magnitude, double direction_weight)
      : gain_(solved.gain_matrix()),
        offset_(solved.offset),
        singular_below_(1e-9 * std::abs(gain_.determinant())),
        magnitude_(magnitude),
        weight_(direction_weight) {}

  double operator()(const Mat3& stored_gain, const Vec3& stored_offset) const {
    if (!(std::abs(stored_gain.determinant()) > singular_below_)) return std::numeric_limits<double>::infinity();
    const Mat3 inverse = stored_gain.inverse();
    const Mat3 a = inverse * gain_ - Mat3::Identity();
    const Vec3 beta = inverse * (offset_ - stored_offset) / magnitude_;
    const Mat3 s = (a + a.transpose()) / 2;
    const double trace = s.trace();
    const double magnitude_part = (2 * s.squaredNorm() + trace * trace) / 15 + beta.squaredNorm() / 3;
    const double vector_part = a.squaredNorm() / 3 + beta.squaredNorm();
    return magnitude_part + weight_ * std::max(vector_part - magnitude_part, 0.0);
  }

  double operator()(const LatticePoint& p, double wire_scale) const {
    Mat3 gain;
    Vec3 offset;
    for (int i = 0; i < 3; ++i) {
      offset[i] = p.offset[std::size_t(i)];
      const double k = p.sensitivity[std::size_t(i)] / wire_scale;
      for (int j = 0; j < 3; ++j) gain(i, j) = k * p.alignment[std::size_t(i)][std::size_t(j)] / 100.0;
    }
    return (*this)(gain, offset);
  }

 private:
  Mat3 gain_;
  Vec3 offset_;
  double singular_below_;
  double magnitude_;
  double weight_;
};

// One axis: a sensitivity (wire value) and the alignment row rounded for it.
struct RowCandidate {
  double score = 0;
  int sensitivity = 0;
  std::array<int, 3> alignment{};
};

// Row i of K R is m = k n / 100 on the device (k the sensitivity, n the alignment row in
// hundredths). A candidate's score is that row's error relative to |m|: its part along the axis
// (a scale error) counted fully, the part across it (half magnitude, half direction once the
// other rows join) at (1 + direction_weight) / 2. Rows of length min_row_length to 1.27 are
// searched, and the `candidates_per_row` best kept.
class RowSearch {
 public:
  RowSearch(const Vec3& m, double wire_scale, const RepresentationSearch& search)
      : m_(m),
        length_(m.norm()),
        axis_(m / m.norm()),
        step_(1.0 / wire_scale),
        across_weight_((1 + search.direction_weight) / 2) {}

  double score(int q, const std::array<int, 3>& n) const {
    const double k = q * step_;
    Vec3 d;
    for (int j = 0; j < 3; ++j) d[j] = (k * n[std::size_t(j)] / 100.0 - m_[j]) / length_;
    const double along = d.dot(axis_);
    return along * along + across_weight_ * std::max(d.squaredNorm() - along * along, 0.0);
  }
  // Each entry rounded for sensitivity q: the best row for it alone; false if it does not fit.
  bool rounded_row(int q, std::array<int, 3>& n) const {
    const double k = q * step_;
    for (int j = 0; j < 3; ++j) {
      const double v = std::round(100.0 * m_[j] / k);
      if (v < kAlignmentMin || v > kAlignmentMax) return false;
      n[std::size_t(j)] = int(v);
    }
    return true;
  }
  // The sensitivity (wire value) that fits row n best: the weighted least-squares k, rounded.
  int best_sensitivity(const std::array<int, 3>& n) const {
    Vec3 v(n[0] / 100.0, n[1] / 100.0, n[2] / 100.0);
    const auto weighted = [&](const Vec3& x) { return across_weight_ * x + (1 - across_weight_) * axis_.dot(x) * axis_; };
    const double k = weighted(v).dot(m_) / weighted(v).dot(v);
    return int(std::round(k / step_));
  }

  const Vec3& m() const { return m_; }
  double length() const { return length_; }
  double step() const { return step_; }

 private:
  Vec3 m_;
  double length_;
  Vec3 axis_;
  double step_;
  double across_weight_;
};

std::vector<RowCandidate> row_candidates(const Vec3& m, double wire_scale, const RepresentationSearch& search) {
  std::vector<RowCandidate> out;
  if (!(m.norm() > 0)) return out;
  const RowSearch row(m, wire_scale, search);
  int main_axis = 0;
  m.cwiseAbs().maxCoeff(&main_axis);
  const double largest = std::abs(m[main_axis]);
  const int first = std::max(1, int(std::floor(largest / 1.28 / row.step())));
  const int last =
      std::min(kWireMax, int(std::ceil(row.length() / (std::max(search.min_row_length, 0.05) * row.step()))));
  const auto add = [&](int q, const std::array<int, 3>& n) {
    if (q < 1 || q > kWireMax) return;
    out.push_back({row.score(q, n), q, n});
  };
  // The row's largest entry takes each value from 127 (or 128) down to what the longest
  // sensitivity allows.
  const int main_first = int(std::ceil(100.0 * largest / (last * row.step()) - 0.5));
  const int main_last = std::min(128, int(std::floor(100.0 * largest / (first * row.step()) + 0.5)));
  const int main_values = std::max(main_last - main_first + 1, 1);
  if (last - first + 1 <= 8 * main_values) {
    // A coarse lattice (whole counts of a few hundred or less): every sensitivity, its row
    // rounded.
    std::array<int, 3> n{};
    for (int q = first; q <= last; ++q)
      if (row.rounded_row(q, n)) add(q, n);
  } else {
    // A fine lattice (a gyroscope's hundredths, a wide-range accelerometer's 1600 counts): for
    // each value of the largest entry, the rows its sensitivities give (the other entries change
    // their rounding at most once each within it), each with its own best sensitivity.
    const int sign = m[main_axis] < 0 ? -1 : 1;
    for (int main = std::max(main_first, 1); main <= main_last; ++main) {
      const double k_high = 100.0 * largest / (main - 0.5);  // the main entry rounds to `main`
      const double k_low = 100.0 * largest / (main + 0.5);
      // Segment ends: k_low, where each other entry's rounding changes, k_high (unused slots
      // stay at k_high and give empty segments).
      std::array<double, 4> cuts{k_low, k_high, k_high, k_high};
      std::size_t ncuts = 1;
      for (int j = 0; j < 3; ++j) {
        if (j == main_axis || m[j] == 0) continue;
        // Where entry j's rounding changes inside (k_low, k_high): 100 m_j / k = n + 0.5.
        const double at_low = 100.0 * m[j] / k_low, at_high = 100.0 * m[j] / k_high;
        const double half = std::floor(std::max(at_low, at_high) - 0.5) + 0.5;
        if (half > std::min(at_low, at_high)) cuts[ncuts++] = 100.0 * m[j] / half;
      }
      std::sort(cuts.begin(), cuts.end());
      for (std::size_t c = 0; c + 1 < cuts.size(); ++c) {
        if (!(cuts[c + 1] > cuts[c])) continue;
        const double k_mid = (cuts[c] + cuts[c + 1]) / 2;
        std::array<int, 3> n{};
        bool fits = true;
        for (int j = 0; j < 3; ++j) {
          const double v = j == main_axis ? sign * main : std::round(100.0 * m[j] / k_mid);
          fits = fits && v >= kAlignmentMin && v <= kAlignmentMax;
          n[std::size_t(j)] = int(v);
        }
        if (!fits) continue;
        const int q = row.best_sensitivity(n);
        for (const int d : {-1, 0, 1}) add(q + d, n);
      }
    }
  }
  const std::size_t keep = std::min(out.size(), std::size_t(std::max(search.candidates_per_row, 1)));
  std::partial_sort(out.begin(), out.begin() + std::ptrdiff_t(keep), out.end(),
                    [](const RowCandidate& a, const RowCandidate& b) { return a.score < b.score; });
  out.resize(keep);
  return out;
}

bool in_field(const LatticePoint& p) {
  for (int i = 0; i < 3; ++i) {
    if (p.offset[std::size_t(i)] < -32768 || p.offset[std::size_t(i)] > 32767) return false;
    if (p.sensitivity[std::size_t(i)] < 1 || p.sensitivity[std::size_t(i)] > kWireMax) return false;
    for (int j = 0; j < 3; ++j) {
      const int n = p.alignment[std::size_t(i)][std::size_t(j)];
      if (n < kAlignmentMin || n > kAlignmentMax) return false;
    }
  }
  return true;
}

// Steepest descent over single steps of every integer (offsets, sensitivities, alignment
// entries) and over a sensitivity step with its row rounded again: what the joint choice of the
// rows' candidates leaves (couplings through M'^-1, a rounding that cancels another row's).
void descend(LatticePoint& p, double& value, const Objective& objective, const Mat3& solved_gain, double wire_scale) {
  for (int sweep = 0; sweep < kMaxDescentSweeps; ++sweep) {
    LatticePoint best = p;
    double best_value = value;
    const auto consider = [&](const LatticePoint& q) {
      if (!in_field(q)) return;
      const double v = objective(q, wire_scale);
      if (v < best_value) {
        best_value = v;
        best = q;
      }
    };
    for (int i = 0; i < 3; ++i) {
      for (const int d : {-1, 1}) {
        LatticePoint q = p;
        q.offset[std::size_t(i)] += d;
        consider(q);
        q = p;
        q.sensitivity[std::size_t(i)] += d;
        consider(q);
        // The same sensitivity step with the row rounded for it.
        const double k = q.sensitivity[std::size_t(i)] / wire_scale;
        for (int j = 0; j < 3; ++j)
          q.alignment[std::size_t(i)][std::size_t(j)] = int(std::clamp(
              std::round(100.0 * solved_gain(i, j) / k), double(kAlignmentMin), double(kAlignmentMax)));
        consider(q);
        for (int j = 0; j < 3; ++j) {
          q = p;
          q.alignment[std::size_t(i)][std::size_t(j)] += d;
          consider(q);
        }
      }
    }
    if (!(best_value < value)) return;
    p = best;
    value = best_value;
  }
}

std::string_view quantity_name(SensorKind sensor) {
  switch (sensor) {
    case SensorKind::LnAccel:
    case SensorKind::WrAccel: return "|g|";
    case SensorKind::Gyro: return "rate";
    case SensorKind::Mag: return "|m|";
  }
  return "|x|";
}

std::string_view magnitude_words(SensorKind sensor) {
  switch (sensor) {
    case SensorKind::LnAccel:
    case SensorKind::WrAccel: return "gravity";
    case SensorKind::Gyro: return "100 deg/s";
    case SensorKind::Mag: return "the local field";
  }
  return "the typical magnitude";
}

// Without a predicted error (the Shimmer method, manual entry), storing is judged against what a
// careful calibration of that kind reaches: the best method's poorAccuracy bounds for the
// gyroscope and the magnetometer; for accelerometers twice theirs, about the Shimmer method's
// |g| error with faces placed to 0.25 deg (0.24 %, docs/calibration.md section 3), since the
// format's own floor is about 0.1 %.
double storage_bound_without_uncertainty_pct(SensorKind sensor) {
  switch (sensor) {
    case SensorKind::LnAccel:
    case SensorKind::WrAccel: return 0.2;
    case SensorKind::Gyro: return 0.3;
    case SensorKind::Mag: return 0.5;
  }
  return 0.1;
}

const calibration::QualityFigure* find_figure(std::span<const calibration::QualityFigure> q, std::string_view name) {
  for (const auto& f : q)
    if (f.name == name) return &f;
  return nullptr;
}

}  // namespace

double typical_magnitude(SensorKind sensor, std::string_view output_unit) {
  switch (sensor) {
    case SensorKind::LnAccel:
    case SensorKind::WrAccel: return kStandardGravity;
    case SensorKind::Gyro: return 100.0;
    case SensorKind::Mag: return output_unit == "Ga" ? 0.5 : 1.0;
  }
  return 1.0;
}

StorageError storage_error(const CalibrationParameters& solved, const CalibrationParameters& stored, double magnitude) {
  StorageError e;
  const Mat3 inverse = stored.gain_matrix().inverse();
  const Mat3 to_stored = inverse * solved.gain_matrix();
  const Vec3 shift = inverse * (solved.offset - stored.offset) / magnitude;
  double vector_ss = 0, norm_ss = 0, angle_ss = 0;
  const auto& directions = storage_directions();
  for (const Vec3& x : directions) {
    const Vec3 c = to_stored * x + shift;  // calibrated output of the stored parameters, in units of |x|
    const double vector = (c - x).norm();
    const double norm = c.norm() - 1.0;
    const double angle = angle_between_deg(c, x);
    vector_ss += vector * vector;
    norm_ss += norm * norm;
    angle_ss += angle * angle;
    e.error_max_pct = std::max(e.error_max_pct, vector * 100);
    e.norm_error_max_pct = std::max(e.norm_error_max_pct, std::abs(norm) * 100);
  }
  const double n = double(directions.size());
  e.error_rms_pct = std::sqrt(vector_ss / n) * 100;
  e.norm_error_rms_pct = std::sqrt(norm_ss / n) * 100;
  e.direction_error_rms_deg = std::sqrt(angle_ss / n);
  return e;
}

Result<DeviceRepresentation> choose_device_representation(const CalibrationParameters& solved, SensorKind sensor,
                                                          sensors::Hardware hw, double magnitude,
                                                          const RepresentationSearch& search) {
  // Rounding each number alone: the baseline, and the error when the values do not fit.
  auto rounded = rounded_to_device_format(solved, sensor, hw);
  if (!rounded && rounded.error().code != "invalidParameters") return rounded.error();
  if (auto v = calibration::validate(solved); !v) return v.error();
  const double wire_scale = sensitivity_wire_scale(sensor, hw);
  const Objective objective(solved, magnitude, search.direction_weight);
  const Mat3 gain = solved.gain_matrix();

  LatticePoint start;
  for (int i = 0; i < 3; ++i) start.offset[std::size_t(i)] = int(std::round(solved.offset[i]));
  std::array<std::vector<RowCandidate>, 3> rows;
  for (int i = 0; i < 3; ++i) {
    rows[std::size_t(i)] = row_candidates(gain.row(i).transpose(), wire_scale, search);
    if (rows[std::size_t(i)].empty()) {
      if (!rounded) return rounded.error();
      return DeviceRepresentation{*rounded, storage_error(solved, *rounded, magnitude)};
    }
  }
  // Every combination of the rows' candidates, then descent from the best.
  LatticePoint best = start;
  double best_value = std::numeric_limits<double>::infinity();
  LatticePoint p = start;
  for (const auto& a : rows[0])
    for (const auto& b : rows[1])
      for (const auto& c : rows[2]) {
        const RowCandidate* pick[3] = {&a, &b, &c};
        for (int i = 0; i < 3; ++i) {
          p.sensitivity[std::size_t(i)] = pick[i]->sensitivity;
          p.alignment[std::size_t(i)] = pick[i]->alignment;
        }
        const double v = objective(p, wire_scale);
        if (v < best_value) {
          best_value = v;
          best = p;
        }
      }
  descend(best, best_value, objective, gain, wire_scale);

  CalibrationParameters chosen = parameters_of(best, wire_scale);
  if (rounded) {
    // Per-number rounding stays unless the joint choice is clearly better: values that are
    // representable come back exactly as they are.
    const double rounded_value = objective(rounded->gain_matrix(), rounded->offset);
    if (!(best_value < rounded_value * (1 - 1e-6) - 1e-24)) chosen = *rounded;
  }
  auto block = encode_calibration_block(chosen, sensor, hw);
  if (!block) return block.error();
  const CalibrationParameters held = decode_calibration_block(*block, sensor, hw).parameters;
  return DeviceRepresentation{held, storage_error(solved, held, magnitude)};
}

Result<CalibrationParameters> as_stored_on_device(const CalibrationParameters& p, SensorKind sensor,
                                                  sensors::Hardware hw, std::string_view output_unit) {
  auto r = choose_device_representation(p, sensor, hw, typical_magnitude(sensor, output_unit));
  if (!r) return r.error();
  return r->parameters;
}

void add_storage_figures(std::vector<calibration::QualityFigure>& quality, const StorageError& e, SensorKind sensor) {
  const std::string over = fmt::format("over every direction of {}", magnitude_words(sensor));
  const std::string_view q = quantity_name(sensor);
  quality.push_back({"as_stored_error_rms_pct", e.error_rms_pct, "%",
                     fmt::format("calibrated error of the parameters as the device stores them (whole counts, "
                                 "alignment in hundredths) against these, RMS {}", over)});
  quality.push_back({"as_stored_error_max_pct", e.error_max_pct, "%",
                     fmt::format("the same error's maximum {}", over)});
  quality.push_back({"as_stored_norm_error_rms_pct", e.norm_error_rms_pct, "%",
                     fmt::format("{} error of the parameters as the device stores them against these, RMS {}", q,
                                 over)});
  quality.push_back({"as_stored_norm_error_max_pct", e.norm_error_max_pct, "%",
                     fmt::format("the same {} error's maximum {}", q, over)});
  quality.push_back({"as_stored_direction_error_rms_deg", e.direction_error_rms_deg, "deg",
                     fmt::format("direction error of the parameters as the device stores them, RMS {}", over)});
}

std::optional<calibration::Warning> storage_cost_warning(SensorKind sensor, const StorageError& e,
                                                         std::span<const calibration::QualityFigure> solution_quality) {
  const bool gyro = sensor == SensorKind::Gyro;
  const auto* norm_predicted =
      find_figure(solution_quality, gyro ? "predicted_scale_error_rms_pct" : "predicted_norm_error_rms_pct");
  const auto* direction_predicted =
      sensor == SensorKind::Mag
          ? nullptr
          : find_figure(solution_quality, gyro ? "predicted_axis_error_rms_deg" : "predicted_direction_error_rms_deg");
  const std::string_view q = quantity_name(sensor);
  const std::string cost =
      fmt::format("Stored on the device these parameters calibrate with a {} error of {:.3f} % RMS ({:.3f} % at "
                  "most) and a direction error of {:.3f} deg RMS against their full precision",
                  q, e.norm_error_rms_pct, e.norm_error_max_pct, e.direction_error_rms_deg);
  std::string why;
  if (norm_predicted) {
    const bool norm_exceeds = e.norm_error_rms_pct > norm_predicted->value;
    const bool direction_exceeds = direction_predicted && e.direction_error_rms_deg > direction_predicted->value;
    if (!norm_exceeds && !direction_exceeds) return std::nullopt;
    why = fmt::format(", more than the solution's own predicted error ({} {:.4f} % RMS{})", q,
                      norm_predicted->value,
                      direction_predicted ? fmt::format(", direction {:.3f} deg", direction_predicted->value)
                                          : std::string());
  } else {
    const double bound = storage_bound_without_uncertainty_pct(sensor);
    if (!(e.norm_error_rms_pct > bound)) return std::nullopt;
    why = fmt::format(", more than {:g} % (the solution has no predicted error to compare with)", bound);
  }
  return calibration::Warning{
      calibration::codes::kStorageCostsAccuracy, cost + why,
      "the device's format (whole counts, alignment in hundredths) holds nothing closer: these are already the best "
      "values it can store. Where the difference matters, calibrate on the host with the application's parameters "
      "(params.get source app), which keep full precision"};
}

void report_storage(calibration::Solution& s, sensors::Hardware hw) {
  auto r = choose_device_representation(s.parameters, s.sensor, hw, typical_magnitude(s.sensor, s.output_unit));
  if (!r) {
    s.warnings.push_back({calibration::codes::kNotStorable,
                          fmt::format("the device cannot store these parameters: {}", r.error().message),
                          r.error().hint});
    return;
  }
  add_storage_figures(s.quality, r->error, s.sensor);
  if (auto w = storage_cost_warning(s.sensor, r->error, s.quality)) s.warnings.push_back(std::move(*w));
}

}  // namespace shimmercal::protocol
