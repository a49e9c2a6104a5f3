#include "core/calibration/best_mag.hpp"

#include <Eigen/Cholesky>
#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <Eigen/SVD>
#include <algorithm>
#include <cmath>
#include <fmt/format.h>

#include "core/calibration/best_common.hpp"
#include "core/calibration/coverage.hpp"
#include "core/calibration/ellipsoid.hpp"
#include "core/calibration/field_sphere.hpp"

namespace shimmercal::calibration {
namespace {

using best::warning;

constexpr std::size_t kMinSamples = 50;
// Coverage (% of the 100 equal-area bins) needed to fit gains and soft iron; below the
// refusal level the data is a ring or a cap (a yaw-only rotation) and nothing is determined.
constexpr double kFullModelCoveragePct = 60.0;
constexpr double kRefuseCoveragePct = 20.0;
// A full fit whose gains are this uncertain (relative SD) is treated as poor coverage
// (calibration.md §8).
constexpr double kMaxGainSd = 0.003;
// What the reduced models leave out (1 sigma, relative to the gain): per-axis gain spread and
// soft-iron / non-orthogonality cross terms of a Shimmer3 magnetometer (calibration.md §7.1).
constexpr double kUnmodelledGain = 0.03;
constexpr double kUnmodelledCross = 0.02;
constexpr double kOrientationPrior_rad = 3.0 * kRadPerDeg;
constexpr double kOutlierMinRelative = 0.02;  // |m| off by this much and 6 robust SDs
constexpr double kWarnNormPct = 0.5;
constexpr double kWarnHeadingDeg = 1.0;
constexpr double kRefuseNormPct = 5.0;
constexpr double kPoleGapWarnDeg = 45.0;
constexpr std::size_t kLinearAlignmentMinPoses = 10;
constexpr std::size_t kMinAlignmentPoses = 4;
constexpr double kPoseFieldTolerance = 0.03;   // a pose whose |m| is off by more is disturbed
constexpr double kFieldChangeRatio = 3.0;      // slow variance / white-noise variance
constexpr double kDefaultDipDeg = 60.0;        // for the heading figure without an alignment

struct Candidate {
  EllipsoidFit fit;
  Eigen::Matrix<double, 9, 9> covariance;  // with the priors of what the model leaves out
  double predicted_norm_pct = 0;
};

// Covariance of the full ellipsoid vector including the typical size of the terms a reduced
// model does not estimate, so its predicted error is honest.
Eigen::Matrix<double, 9, 9> with_model_priors(const EllipsoidFit& f) {
  Eigen::Matrix<double, 9, 9> c = f.covariance;
  const Mat3& t = f.ellipsoid.shape;
  const double mean_diag = t.diagonal().cwiseAbs().mean();
  if (f.model == EllipsoidModel::Scaled)
    for (int i = 0; i < 3; ++i) c(i, i) += std::pow(kUnmodelledGain * t(i, i), 2);
  if (f.model != EllipsoidModel::Full)
    for (int i = 3; i < 6; ++i) c(i, i) += std::pow(kUnmodelledCross * mean_diag, 2);
  return c;
}

ParameterVector shimmer_form(const Eigen::VectorXd& x, const Mat3& q) {
  const Ellipsoid e = from_vector(x.head<9>());
  const Mat3 minv = rotation_from_vector(x.segment<3>(9)) * q * e.shape;
  return pack(from_gain_matrix(minv.inverse(), e.center));
}

ParameterCovariance shimmer_covariance(const Ellipsoid& e, const Mat3& q, const Eigen::Matrix<double, 9, 9>& cov_e,
                                       const Mat3& cov_rotation) {
  Eigen::VectorXd x(12);
  x << to_vector(e), Vec3::Zero();
  Eigen::MatrixXd cov_x = Eigen::MatrixXd::Zero(12, 12);
  cov_x.topLeftCorner<9, 9>() = cov_e;
  cov_x.bottomRightCorner<3, 3>() = cov_rotation;
  Eigen::VectorXd step(12);
  const double tscale = e.shape.diagonal().cwiseAbs().mean();
  for (int i = 0; i < 6; ++i) step[i] = 1e-6 * tscale;
  for (int i = 6; i < 9; ++i) step[i] = 1e-4;
  for (int i = 9; i < 12; ++i) step[i] = 1e-7;
  return propagate([&q](const Eigen::VectorXd& v) { return shimmer_form(v, q); }, x, cov_x, step);
}

Candidate make_candidate(EllipsoidFit f, const Mat3& q0, double radius) {
  Candidate c;
  c.covariance = with_model_priors(f);
  const ParameterCovariance cov = shimmer_covariance(f.ellipsoid, q0, c.covariance, Mat3::Zero());
  Eigen::VectorXd x(12);
  x << to_vector(f.ellipsoid), Vec3::Zero();
  const CalibrationParameters p = unpack(shimmer_form(x, q0));
  c.predicted_norm_pct = predict_vector_errors(p, cov, radius, fibonacci_sphere(200)).norm_rms_pct;
  c.fit = std::move(f);
  return c;
}

double max_relative_gain_sd(const EllipsoidFit& f) {
  double m = 0;
  for (int i = 0; i < 3; ++i)
    m = std::max(m, std::sqrt(std::max(0.0, f.covariance(i, i))) / std::abs(f.ellipsoid.shape(i, i)));
  return m;
}

std::string model_name(EllipsoidModel m) {
  switch (m) {
    case EllipsoidModel::Full: return "offset, gains and soft iron";
    case EllipsoidModel::Diagonal: return "offset and per-axis gains";
    case EllipsoidModel::Scaled: return "offset and overall scale (datasheet gains)";
  }
  return "";
}

// Constant-dip alignment: Q (and c) with a_i · (Q m_i) = c for unit gravity a_i and unit
// field m_i, by Gauss-Newton on a rotation increment and c.
struct DipFit {
  Mat3 q = Mat3::Identity();
  double c = 0;
  Mat3 cov_rotation = Mat3::Zero();
  double rms_residual = 0;
  bool ok = false;
};

DipFit fit_dip(const std::vector<Vec3>& a, const std::vector<Vec3>& m, const Mat3& q_start) {
  DipFit d;
  d.q = q_start;
  const std::size_t n = a.size();
  double c = 0;
  for (std::size_t i = 0; i < n; ++i) c += a[i].dot(d.q * m[i]);
  c /= double(n);
  Eigen::Matrix4d jtj;
  for (int it = 0; it < 30; ++it) {
    jtj.setZero();
    Eigen::Vector4d jtr = Eigen::Vector4d::Zero();
    for (std::size_t i = 0; i < n; ++i) {
      const Vec3 qm = d.q * m[i];
      const double r = a[i].dot(qm) - c;
      Eigen::Vector4d j;
      j << qm.cross(a[i]), -1.0;
      jtj += j * j.transpose();
      jtr += j * r;
    }
    const Eigen::Vector4d dx = jtj.ldlt().solve(-jtr);
    if (!dx.allFinite()) return d;
    d.q = rotation_from_vector(dx.head<3>()) * d.q;
    c += dx[3];
    if (dx.norm() < 1e-13) break;
  }
  double ss = 0;
  for (std::size_t i = 0; i < n; ++i) ss += std::pow(a[i].dot(d.q * m[i]) - c, 2);
  const double s2 = ss / std::max(1.0, double(n) - 4.0);
  double cond = 0;
  const Eigen::MatrixXd cov = covariance_from_normal_matrix(jtj, s2, &cond);
  if (cond < 1e-9 || !d.q.allFinite()) return d;
  d.cov_rotation = cov.topLeftCorner<3, 3>();
  d.c = c;
  d.rms_residual = std::sqrt(ss / double(n));
  d.ok = true;
  return d;
}

// Linear start: a_iᵀ N m_i - c = 0 for N = s Q, smallest eigenvector of DᵀD; N projected onto
// the rotations (or rotation-reflections, det_sign < 0).
Mat3 linear_dip_start(const std::vector<Vec3>& a, const std::vector<Vec3>& m, double det_sign) {
  Eigen::Matrix<double, 10, 10> dtd = Eigen::Matrix<double, 10, 10>::Zero();
  for (std::size_t i = 0; i < a.size(); ++i) {
    Eigen::Matrix<double, 10, 1> row;
    for (int j = 0; j < 3; ++j)
      for (int k = 0; k < 3; ++k) row[3 * j + k] = a[i][j] * m[i][k];
    row[9] = -1.0;
    dtd += row * row.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 10, 10>> eig(dtd);
  Eigen::Matrix<double, 10, 1> v = eig.eigenvectors().col(0);
  Mat3 nm;
  for (int j = 0; j < 3; ++j)
    for (int k = 0; k < 3; ++k) nm(j, k) = v[3 * j + k];
  if (nm.determinant() * det_sign < 0) nm = -nm;
  Eigen::JacobiSVD<Mat3> svd(nm, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 dd = Mat3::Identity();
  if ((svd.matrixU() * svd.matrixV().transpose()).determinant() * det_sign < 0) dd(2, 2) = -1;
  return svd.matrixU() * dd * svd.matrixV().transpose();
}

// White noise has a variance of half the mean squared difference of neighbours; a field
// that changes slowly raises the variance only.
bool field_changing(const SensorSeries& ms, std::size_t begin, std::size_t end) {
  end = std::min(end, ms.size());
  if (end < begin + 20) return false;
  const auto st = best::stats_of(ms, begin, end);
  Vec3 diff = Vec3::Zero();
  for (std::size_t i = begin + 1; i < end; ++i) diff += (to_vec3(ms.raw[i]) - to_vec3(ms.raw[i - 1])).cwiseAbs2();
  diff /= 2.0 * double(st.n - 1);
  return st.variance.sum() > kFieldChangeRatio * diff.cwiseMax(Vec3::Constant(0.25)).sum();
}

struct AlignmentPose {
  Vec3 mag_mean;
  Vec3 accel_mean;
  std::string label;
  bool field_changing = false;
};

void collect_alignment_poses(const CalibrationRun& r, SensorKind accel, const std::optional<NoiseLevels>& noise,
                             std::vector<AlignmentPose>& out, std::vector<Warning>& warnings) {
  for (const auto& sp : best::still_poses(r, accel, noise, warnings)) {
    const auto& ms = sp.step->of(SensorKind::Mag);
    const auto& as = sp.step->of(accel);
    if (ms.size() != as.size()) continue;  // the interval indexes every series of the step
    const auto mst = best::stats_of(ms, sp.interval.begin, sp.interval.end);
    const auto ast = best::stats_of(as, sp.interval.begin, sp.interval.end);
    if (mst.n < 2 || ast.n < 2) continue;
    AlignmentPose p{mst.mean, ast.mean, sp.label, field_changing(ms, sp.interval.begin, sp.interval.end)};
    out.push_back(p);
  }
}

}  // namespace

Result<Solution> solve_best_mag(const CalibrationRun& run, const BestContext& ctx) {
  if (run.sensor != SensorKind::Mag)
    return make_error("wrongSensor", "the magnetometer solver was given a run of another sensor");
  const auto ds = best::datasheet(run.device, SensorKind::Mag);
  if (!ds)
    return make_error("unknownSensor", "no datasheet parameters for the magnetometer of this device",
                      "check the device's chips and range");
  const double radius = (ctx.field_gauss && *ctx.field_gauss > 0) ? *ctx.field_gauss : 1.0;
  std::vector<Warning> warnings;

  // 1. Samples.
  const auto chip = run.device.chips.mag;
  const sensors::SampleLimits limits = chip ? sensors::sample_limits(SensorKind::Mag, *chip) : sensors::SampleLimits{};
  std::vector<Vec3> samples;
  std::size_t overflow = 0;
  std::vector<std::string> changing;  // static captures during which the field changed
  int pose_number = 0;
  for (const auto& step : run.steps) {
    const auto& ms = step.of(SensorKind::Mag);
    if (step.step == "pose") ++pose_number;
    if (best::is_static_step(step.step) && field_changing(ms, 0, ms.size())) {
      changing.push_back(step.step == "pose" ? fmt::format("pose {}", pose_number) : step.step);
      continue;
    }
    for (const auto& r : ms.raw) {
      if (limits.overflowed(r)) {
        ++overflow;
        continue;
      }
      samples.push_back(to_vec3(r));
    }
  }
  if (overflow > 0)
    warnings.push_back(warning("magOverflow",
                               fmt::format("{} magnetometer readings overflowed (-4096) and were ignored", overflow),
                               "choose a larger magnetometer range, or move away from magnets"));
  if (samples.size() < kMinSamples)
    return make_error("tooFewSamples",
                      fmt::format("{} magnetometer readings; the fit needs at least {}", samples.size(), kMinSamples),
                      "rotate the device for 30 s or more during rotate-xyz");

  // 2. Coverage from a sphere fit with the datasheet shape.
  auto field_sphere = fit_field_sphere(samples, *ds);
  if (!field_sphere)
    return make_error("poorCoverage", "the magnetometer readings do not span a sphere (planar or constant data)",
                      "rotate the device through all attitudes: upside down and on every side");
  const Mat3 q0 = field_sphere->to_case;
  const double det_sign = q0.determinant() < 0 ? -1.0 : 1.0;
  const Ellipsoid* sphere = &field_sphere->ellipsoid;
  const SphereCoverage coverage0 = field_coverage(samples, *field_sphere);
  if (coverage0.covered_pct() < kRefuseCoveragePct)
    return make_error(
        "poorCoverage",
        fmt::format("the rotation covered {:.0f} % of the sphere of field directions, too little for any calibration "
                    "(a rotation mostly about one axis)",
                    coverage0.covered_pct()),
        "also turn the device upside down and on its sides, slowly, for 30 s or more");

  // 3. Model order by coverage.
  EllipsoidFitOptions opt;
  opt.radius = radius;
  std::vector<Candidate> candidates;
  const bool good_coverage = coverage0.covered_pct() >= kFullModelCoveragePct;
  if (good_coverage) {
    auto alg = fit_ellipsoid_algebraic(samples);
    auto full = refine_ellipsoid(samples, alg ? *alg : *sphere, EllipsoidModel::Full, opt);
    if (full && !full->lsq.rank_deficient && max_relative_gain_sd(*full) <= kMaxGainSd)
      candidates.push_back(make_candidate(std::move(*full), q0, radius));
  }
  if (candidates.empty()) {
    for (EllipsoidModel m : {EllipsoidModel::Diagonal, EllipsoidModel::Scaled}) {
      auto f = refine_ellipsoid(samples, *sphere, m, opt);
      if (f && !f->lsq.rank_deficient) candidates.push_back(make_candidate(std::move(*f), q0, radius));
    }
  }
  if (candidates.empty())
    return make_error("poorCoverage",
                      fmt::format("no magnetometer model is determined by this rotation ({:.0f} % of the sphere)",
                                  coverage0.covered_pct()),
                      "also turn the device upside down and on its sides, slowly, for 30 s or more");
  auto chosen = std::min_element(candidates.begin(), candidates.end(), [](const auto& x, const auto& y) {
    return x.predicted_norm_pct < y.predicted_norm_pct;
  });
  Candidate cand = std::move(*chosen);

  // 4. Field-magnitude outliers: drop and refit once.
  std::size_t outliers = 0;
  {
    std::vector<double> dev;
    dev.reserve(samples.size());
    for (const Vec3& u : samples) dev.push_back(std::abs(cand.fit.ellipsoid.apply(u).norm() / radius - 1.0));
    std::vector<double> sorted = dev;
    std::nth_element(sorted.begin(), sorted.begin() + long(sorted.size() / 2), sorted.end());
    const double robust_sd = 1.4826 * sorted[sorted.size() / 2];
    const double limit = std::max(kOutlierMinRelative, 6.0 * robust_sd);
    std::vector<Vec3> kept;
    for (std::size_t i = 0; i < samples.size(); ++i)
      if (dev[i] <= limit) kept.push_back(samples[i]);
    outliers = samples.size() - kept.size();
    if (outliers > 0 && kept.size() >= kMinSamples) {
      // refine_ellipsoid takes a radius-1 start.
      Ellipsoid start = cand.fit.ellipsoid;
      start.shape /= radius;
      auto refit = refine_ellipsoid(kept, start, cand.fit.model, opt);
      if (refit && !refit->lsq.rank_deficient) {
        cand = make_candidate(std::move(*refit), q0, radius);
        samples = std::move(kept);
      }
    }
    const double pct = 100.0 * double(outliers) / double(samples.size() + outliers);
    if (pct > 1.0)
      warnings.push_back(warning(
          "fieldOutliers",
          fmt::format("{:.1f} % of the readings are more than {:.0f} % off the field strength and were ignored", pct,
                      limit * 100),
          "keep away from magnets, metal furniture, laptops and phones while calibrating"));
  }
  const Ellipsoid& ell = cand.fit.ellipsoid;  // |T(u - b)| = radius

  // 5. Rotation to the case frame from the constant dip angle.
  Mat3 q = q0;
  Mat3 cov_rotation = Mat3::Identity() * (kOrientationPrior_rad * kOrientationPrior_rad);
  std::optional<double> dip_deg;
  double dip_rms_deg = 0;
  std::size_t alignment_poses = 0;
  const auto ref = best::accel_reference(run, ctx, warnings);
  if (ref) {
    std::vector<AlignmentPose> poses;
    collect_alignment_poses(run, ref->sensor, best::static_step_noise(run, ref->sensor), poses, warnings);
    for (const CalibrationRun* rel : ctx.related_runs) {
      if (!rel || rel == &run) continue;
      if (!rel->device.id.empty() && !run.device.id.empty() && rel->device.id != run.device.id) continue;
      if (rel->device.range_of(SensorKind::Mag) != run.device.range_of(SensorKind::Mag)) continue;
      if (rel->device.range_of(ref->sensor) != run.device.range_of(ref->sensor)) continue;
      std::vector<Warning> ignored;  // about the related run, not this one
      collect_alignment_poses(*rel, ref->sensor, best::static_step_noise(*rel, ref->sensor), poses, ignored);
    }
    auto cal = Calibrator::create(ref->parameters);
    std::vector<Vec3> a, m;
    std::vector<std::string> disturbed;
    for (const auto& p : poses) {
      const Vec3 mc = ell.apply(p.mag_mean);
      if (p.field_changing) {
        if (std::find(changing.begin(), changing.end(), p.label) == changing.end()) changing.push_back(p.label);
        continue;
      }
      if (std::abs(mc.norm() / radius - 1.0) > kPoseFieldTolerance) {
        disturbed.push_back(p.label);
        continue;
      }
      const Vec3 ac = cal ? cal->apply(p.accel_mean) : Vec3::Zero();
      if (!(ac.norm() > 0)) continue;
      a.push_back(ac.normalized());
      m.push_back(mc.normalized());
    }
    auto list = [](const std::vector<std::string>& v) {
      std::string s;
      for (std::size_t i = 0; i < v.size() && i < 5; ++i) s += (i ? ", " : "") + v[i];
      return v.size() > 5 ? s + ", ..." : s;
    };
    if (!disturbed.empty())
      warnings.push_back(warning("fieldOutliers",
                                 fmt::format("{} static pose(s) saw a field of different strength ({}); they were not "
                                             "used for the alignment",
                                             disturbed.size(), list(disturbed)),
                                 "do the static poses where the rotation was done, away from metal"));
    alignment_poses = a.size();
    if (a.size() >= kMinAlignmentPoses) {
      const Mat3 start = a.size() >= kLinearAlignmentMinPoses ? linear_dip_start(a, m, det_sign) : q0;
      DipFit dip = fit_dip(a, m, start);
      if (!dip.ok && a.size() >= kLinearAlignmentMinPoses) dip = fit_dip(a, m, q0);
      if (dip.ok) {
        q = dip.q;
        cov_rotation = dip.cov_rotation;
        dip_deg = std::asin(std::clamp(-dip.c, -1.0, 1.0)) * kDegPerRad;
        dip_rms_deg = dip.rms_residual / std::max(0.05, std::cos(*dip_deg * kRadPerDeg)) * kDegPerRad;
      } else {
        warnings.push_back(warning("fewAlignmentPoses",
                                   "the static poses do not determine the magnetometer's rotation to the case "
                                   "(they share one gravity direction); the datasheet orientation is used",
                                   "hold the device still in 10 or more attitudes spread over all directions"));
      }
    }
    if (a.size() < kMinAlignmentPoses)
      warnings.push_back(warning(
          "noDipAlignment",
          fmt::format("{} static pose(s) with the accelerometer: the magnetometer's rotation to the case is the "
                      "datasheet's, which typically costs a few degrees of heading",
                      a.size()),
          "add 'pose' steps (hold still in 10 or more attitudes) or capture the accelerometer faces with the "
          "magnetometer streaming"));
    else if (a.size() < kLinearAlignmentMinPoses && dip_deg)
      warnings.push_back(warning("fewAlignmentPoses",
                                 fmt::format("the rotation to the case rests on {} static poses, started from the "
                                             "datasheet orientation",
                                             a.size()),
                                 "hold the device still in 10 or more attitudes for a robust alignment"));
  } else {
    warnings.push_back(warning("noDipAlignment",
                               "no accelerometer streams in this run: the magnetometer's rotation to the case is the "
                               "datasheet's, which typically costs a few degrees of heading",
                               "enable an accelerometer during the magnetometer calibration"));
  }
  if (!changing.empty()) {
    std::string names;
    for (std::size_t i = 0; i < changing.size() && i < 5; ++i) names += (i ? ", " : "") + changing[i];
    if (changing.size() > 5) names += ", ...";
    warnings.push_back(warning("fieldChanging",
                               fmt::format("the magnetic field changed while the device was still ({}); those "
                                           "readings were not used",
                                           names),
                               "keep moving magnetic objects and running motors away; hold still in a quiet place"));
  }
  const double rotation_from_datasheet = rotation_angle_deg(q * q0.transpose());

  // Output and its covariance.
  const ParameterCovariance cov = shimmer_covariance(ell, q, cand.covariance, cov_rotation);
  Eigen::VectorXd x(12);
  x << to_vector(ell), Vec3::Zero();
  const CalibrationParameters params = unpack(shimmer_form(x, q));
  if (auto v = validate(params); !v) return v.error();

  Solution sol;
  sol.sensor = SensorKind::Mag;
  sol.method = Method::Best;
  sol.parameters = params;
  sol.output_unit = ctx.field_gauss ? "Ga" : "local";
  sol.uncertainty = uncertainty_from(cov);

  const auto pred = predict_vector_errors(params, cov, radius, fibonacci_sphere(200));
  const double heading = predict_heading_error_deg(params, cov, radius, dip_deg.value_or(kDefaultDipDeg));
  sol.add_figure("predicted_norm_error_rms_pct", pred.norm_rms_pct, "%",
                 "predicted calibrated |m| error, RMS over all orientations (% of the field)");
  sol.add_figure("predicted_heading_error_rms_deg", heading, "deg",
                 dip_deg ? "predicted tilt-compensated heading error, RMS over all attitudes"
                         : "predicted heading error, RMS over attitudes, for a dip of 60 deg (no dip measured)");
  sol.add_figure("residual_norm_rms_pct", cand.fit.rms_residual * 100.0, "%",
                 "RMS of |m| misfit over the readings (noise; not a quality measure on its own)");
  SphereCoverage coverage;
  auto cal_final = Calibrator::create(params);
  for (const Vec3& u : samples) coverage.add(cal_final ? cal_final->apply(u) : Vec3(q * ell.apply(u)));
  sol.add_figure("coverage_pct", coverage.covered_pct(), "%",
                 "share of 100 equal-area sphere regions the field direction visited");
  sol.add_figure("coverage_gap_score", coverage.gap_score(), "",
                 "empty regions + 0.2 x regions with one reading (0 is perfect)");
  std::vector<std::string> far_poles;
  for (int p = 0; p < 6; ++p) {
    const double gap = coverage.pole_gap_deg()[std::size_t(p)];
    sol.add_figure(fmt::format("pole_gap_{}_deg", pole_name(p)), gap, "deg",
                   fmt::format("closest approach of the field direction to the case {} axis", pole_name(p)));
    if (gap > kPoleGapWarnDeg) far_poles.push_back(pole_name(p));
  }
  sol.add_figure("model_parameters", double(parameter_count(cand.fit.model)), "",
                 "9 = offset, gains, soft iron; 6 = offset and per-axis gains; 4 = offset and scale");
  sol.add_figure("sample_count", double(samples.size()), "", "readings used");
  sol.add_figure("outlier_count", double(outliers), "", "readings ignored as field-magnitude outliers");
  sol.add_figure("alignment_pose_count", double(alignment_poses), "", "static poses used for the dip alignment");
  if (dip_deg) {
    sol.add_figure("dip_deg", *dip_deg, "deg", "measured inclination of the field below the horizon");
    sol.add_figure("dip_residual_rms_deg", dip_rms_deg, "deg", "RMS scatter of the dip angle over the static poses");
  }
  sol.add_figure("rotation_from_datasheet_deg", rotation_from_datasheet, "deg",
                 "rotation between the fitted axes and the datasheet orientation");

  if (cand.fit.model != EllipsoidModel::Full)
    warnings.push_back(warning(
        "poorCoverage",
        fmt::format("{}: only the {} were fitted; expect |m| errors of {:.1f} % or more and heading errors of "
                    "{:.1f} deg or more",
                    good_coverage ? fmt::format("the readings ({:.0f} % of the sphere) do not determine gains and "
                                                "soft iron well enough",
                                                coverage0.covered_pct())
                                  : fmt::format("the rotation covered {:.0f} % of the sphere, too little to fit "
                                                "gains and soft iron",
                                                coverage0.covered_pct()),
                    model_name(cand.fit.model), pred.norm_rms_pct, heading),
        "also turn the device upside down and on its sides, slowly, for 30 s or more"));
  else if (!far_poles.empty()) {
    std::string s;
    for (std::size_t i = 0; i < far_poles.size(); ++i) s += (i ? ", " : "") + far_poles[i];
    warnings.push_back(warning("poleGap",
                               fmt::format("the field never came within {:.0f} deg of the case axes {}",
                                           kPoleGapWarnDeg, s),
                               "turn the device so that each of these axes points down into the ground once"));
  }
  if (rotation_from_datasheet > 20.0)
    warnings.push_back(warning("unexpectedOrientation",
                               fmt::format("the fitted axes are {:.0f} deg away from the datasheet orientation",
                                           rotation_from_datasheet),
                               "fine with your own axis convention; otherwise check the accelerometer calibration"));
  if (pred.norm_rms_pct > kRefuseNormPct)
    return make_error("poorAccuracy",
                      fmt::format("the calibration would leave a |m| error of about {:.1f} % RMS", pred.norm_rms_pct),
                      "also turn the device upside down and on its sides, slowly, for 30 s or more");
  if (cand.fit.model == EllipsoidModel::Full && pred.norm_rms_pct > kWarnNormPct)
    warnings.push_back(warning("poorAccuracy",
                               fmt::format("predicted |m| error {:.2f} % RMS, heading {:.2f} deg RMS",
                                           pred.norm_rms_pct, heading),
                               "rotate longer and more evenly; add static poses for the alignment"));
  else if (cand.fit.model == EllipsoidModel::Full && heading > kWarnHeadingDeg) {
    // |m| is fine, so say what limits the heading: the rotation to the case or the intrinsics.
    const double heading_intrinsic = predict_heading_error_deg(
        params, shimmer_covariance(ell, q, cand.covariance, Mat3::Zero()), radius, dip_deg.value_or(kDefaultDipDeg));
    const bool from_rotation = heading_intrinsic <= kWarnHeadingDeg;
    warnings.push_back(warning(
        "poorHeading",
        from_rotation
            ? fmt::format("predicted heading error {:.2f} deg RMS, because the rotation to the case rests on {} "
                          "static pose(s); the |m| error ({:.2f} % RMS) is fine",
                          heading, alignment_poses, pred.norm_rms_pct)
            : fmt::format("predicted heading error {:.2f} deg RMS although the |m| error is fine ({:.2f} % RMS): the "
                          "readings leave gains and soft iron uncertain in some directions",
                          heading, pred.norm_rms_pct),
        from_rotation ? "hold the device still in 10 or more attitudes spread over all directions (pose steps)"
                      : "rotate longer and more evenly, turning each case axis down into the ground once"));
  }
  sol.warnings = std::move(warnings);
  return sol;
}

}  // namespace shimmercal::calibration
