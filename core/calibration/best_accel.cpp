#include "core/calibration/best_accel.hpp"

#include <Eigen/Eigenvalues>
#include <Eigen/LU>
#include <algorithm>
#include <array>
#include <cmath>
#include <fmt/format.h>

#include "core/calibration/best_common.hpp"
#include "core/calibration/ellipsoid.hpp"
#include "core/calibration/shimmer.hpp"

namespace shimmercal::calibration {
namespace {

using best::warning;

constexpr std::size_t kMinPoses = 6;
constexpr std::size_t kFullModelMinPoses = 12;  // distinct attitudes (distinct_attitudes)
// Poses closer than this in direction are one attitude for the model choice: a related run's
// still stretch at a face measures that face again, not the non-orthogonality.
constexpr double kDistinctAttitude_deg = 10.0;
// Typical non-orthogonality of a MEMS triad (calibration.md §7.1): what a 6-parameter fit
// leaves out, counted in its predicted error.
constexpr double kTypicalNonorthogonality_rad = 0.5 * kRadPerDeg;
// How far the datasheet orientation may be trusted when no face constrains a rotation.
constexpr double kOrientationPrior_rad = 3.0 * kRadPerDeg;
// Face placement assumed when too few faces measure it.
constexpr double kPlacementPrior_rad = 1.0 * kRadPerDeg;
constexpr double kFaceMismatch_deg = 15.0;
constexpr double kUnexpectedOrientation_deg = 20.0;
constexpr double kWarnNormErrorPct = 0.1;
constexpr double kRefuseNormErrorPct = 3.0;
constexpr double kPoorFitS2 = 25.0;  // residuals 5x the noise

struct Pose {
  Vec3 mean;
  Vec3 variance;
  std::size_t n = 0;
  std::optional<Face> face;
  std::string label;
};

void add_poses(const CalibrationRun& r, SensorKind sensor, const std::optional<NoiseLevels>& noise,
               std::vector<Pose>& poses, std::vector<Warning>& warnings, bool faces_count) {
  for (const auto& sp : best::still_poses(r, sensor, noise, warnings)) {
    const auto st = best::stats_of(sp.step->of(sensor), sp.interval.begin, sp.interval.end);
    if (st.n < 2) continue;
    poses.push_back({st.mean, st.variance, st.n, faces_count ? sp.face : std::nullopt, sp.label});
  }
}

// The white noise of the accelerometer is the same in every still pose, but a pose's own
// scatter over ~100 samples is known to ±14 % only; weights from it would move the fit away
// from the equal-weight (Ferraris) solution for nothing. So every pose whose scatter agrees
// with the pooled variance (per axis, over the poses that agree) gets the pooled one; a pose
// whose scatter exceeds it significantly (slow motion, vibration) keeps its own.
void pool_noise(std::vector<Pose>& poses) {
  auto agrees = [](const Pose& p, const Vec3& pooled) {
    const double dof = 3.0 * double(p.n - 1);
    const Vec3 floor = pooled.cwiseMax(Vec3::Constant(1.0 / 12.0));  // at least quantisation
    return p.variance.cwiseQuotient(floor).sum() * double(p.n - 1) <= best::chi_square_bound(dof, 3.0);
  };
  auto pooled_over = [&poses](const std::optional<Vec3>& reference, auto&& agree) -> std::optional<Vec3> {
    Vec3 ss = Vec3::Zero();
    double dof = 0;
    for (const auto& p : poses) {
      if (p.n < 2 || (reference && !agree(p, *reference))) continue;
      ss += p.variance * double(p.n - 1);
      dof += double(p.n - 1);
    }
    if (!(dof > 0)) return std::nullopt;
    return Vec3(ss / dof);
  };
  // Twice: the second pool leaves out the poses that disagree with the first.
  const auto first = pooled_over(std::nullopt, agrees);
  if (!first) return;
  const auto pooled = pooled_over(first, agrees);
  if (!pooled) return;
  for (auto& p : poses)
    if (p.n >= 2 && agrees(p, *pooled)) p.variance = *pooled;
}

// Normalised symmetric cross terms xy, xz, yz of the left polar factor P of A (A = P U): the
// non-orthogonality of the calibrated axes, independent of their rotation.
Vec3 cross_terms(const Mat3& a) {
  // P = (A Aᵀ)^½. The iterative solver, not computeDirect: A is near a multiple of the
  // identity, where the closed form loses the digits the forward differences below need.
  const Mat3 p = Eigen::SelfAdjointEigenSolver<Mat3>(a * a.transpose()).operatorSqrt();
  return Vec3(p(0, 1) / std::sqrt(p(0, 0) * p(1, 1)), p(0, 2) / std::sqrt(p(0, 0) * p(2, 2)),
              p(1, 2) / std::sqrt(p(1, 1) * p(2, 2)));
}

struct FaceFit {
  CalibrationParameters params;
  ParameterCovariance cov;
  double placement_rad = 0;  // per-axis SD of the faces' tilt, from the Ferraris residuals
  double s2 = 0;             // misfit against noise and placement (1 = as expected)
};

// The fit with the six faces known (calibration.md §9): x = (A = M⁻¹ row-major, b); for every
// pose the radial residual |A(ū − b)| − g (noise), for every face also the two components of
// A(ū − b) across its axis (noise and placement tilt), and a prior of the typical size on the
// three cross terms. With the faces placed exactly this is the least-squares form of the
// Ferraris solution (18 equations); the worse the placement, the more offsets and gains rest on
// |g| alone and the cross terms on the other poses and the prior. `faces` in kAllFaces order,
// `radial_var` per pose in (m/s²)².
Result<FaceFit> fit_with_faces(const std::vector<Pose>& poses, const std::vector<double>& radial_var,
                               const std::array<const Pose*, 6>& faces, double g) {
  std::array<Vec3, 6> means;
  for (std::size_t i = 0; i < 6; ++i) means[i] = faces[i]->mean;
  const auto ferraris = ferraris_from_face_means(means, g);
  if (!ferraris) return ferraris.error();
  // Ferraris' residuals are the same for both faces of a pair, v_k = M⁻¹(mid_k − b) with mid_k
  // the pair's midpoint, and hold half the pair's tilt difference and the means' noise:
  // E Σ|v_k|² = 2 g² σ² + Σ_k (2/3) tr(M⁻¹ Cov(mid_k) M⁻ᵀ). The noise is counted once, in the
  // residuals' own weights, not again as placement.
  const Mat3 a0 = ferraris->gain_matrix().inverse();
  auto mean_covariance = [&a0](const Pose& p) {  // of the calibrated mean, (m/s²)²
    return Mat3(a0 * p.variance.cwiseMax(Vec3::Constant(1.0 / 12.0)).asDiagonal() * a0.transpose() / double(p.n));
  };
  double residual_ss = 0, noise_ss = 0;
  for (std::size_t k = 0; k < 3; ++k) {
    residual_ss += (a0 * ((means[2 * k] + means[2 * k + 1]) / 2.0 - ferraris->offset)).squaredNorm();
    Mat3 cov_mid = Mat3::Zero();  // calibrated
    for (const Pose* f : {faces[2 * k], faces[2 * k + 1]}) cov_mid += mean_covariance(*f) / 4.0;
    noise_ss += 2.0 / 3.0 * cov_mid.trace();
  }
  FaceFit out;
  // The placement counts only as far as the residuals exceed what the noise can make of them:
  // with exact faces their excess is noise itself, and a placement read from it loosens the
  // faces' directions (whose tangential components fix the offsets of the horizontal axes)
  // and moves the fit away from Ferraris for nothing: up to 2.5 times the Shimmer method's
  // offset error (measured). Under exact placement the sum is noise_ss times a chi-square
  // with 6 degrees of freedom / 6 (three midpoints' deviations from their mean: 3 x 3
  // components less the 3 of the mean). What noise can make is its four-SD tail (p ≈ 3e-5;
  // mean + 3 SDs of 9 degrees of freedom, the rule before, was exceeded in 2 % of exact runs),
  // and only the excess over it is placement: no jump at the bound, and a real placement
  // (0.25 deg: residuals ~1000 times the noise) is read unchanged.
  constexpr double kFerrarisResidualDof = 6.0;
  const double noise_bound_ss = noise_ss * best::chi_square_bound(kFerrarisResidualDof, 4.0) / kFerrarisResidualDof;
  out.placement_rad = std::sqrt(std::max(0.0, residual_ss - noise_bound_ss) / (2.0 * g * g));
  const double tilt_var = out.placement_rad * out.placement_rad * g * g;
  std::vector<Mat3> tangential_cov;
  for (const auto& p : poses) tangential_cov.push_back(p.face ? mean_covariance(p) : Mat3::Zero());

  auto unpack_x = [](const Eigen::VectorXd& x, Mat3& a, Vec3& b) {
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j) a(i, j) = x[3 * i + j];
    b = x.segment<3>(9);
  };
  Eigen::VectorXd x0(12), step(12);
  for (int i = 0; i < 3; ++i)
    for (int j = 0; j < 3; ++j) x0[3 * i + j] = a0(i, j);
  x0.segment<3>(9) = ferraris->offset;
  const double a_scale = a0.cwiseAbs().maxCoeff();
  for (int i = 0; i < 9; ++i) step[i] = 1e-7 * a_scale;
  for (int i = 9; i < 12; ++i) step[i] = 1e-4;  // counts
  auto normal_equations = [&](const Eigen::VectorXd& x, NormalEquations& ne) {
    Mat3 a;
    Vec3 b;
    unpack_x(x, a, b);
    // Residual k · A(ū − b) / sd for a unit vector k (radial: k = c/|c|, minus g/sd): its
    // gradient is (k ⊗ (ū − b), −Aᵀk) / sd.
    Eigen::Matrix<double, 1, 12> row;
    auto add = [&](const Vec3& k, const Vec3& d, double value, double sd) {
      for (int i = 0; i < 3; ++i) row.segment<3>(3 * i) = (k[i] * d / sd).transpose();
      row.segment<3>(9) = -(a.transpose() * k / sd).transpose();
      ne.add(row, value / sd);
    };
    for (std::size_t i = 0; i < poses.size(); ++i) {
      const Vec3 d = poses[i].mean - b;
      const Vec3 c = a * d;
      const double n = c.norm();
      if (!(n > 0)) return false;
      add(c / n, d, n - g, std::sqrt(radial_var[i]));
      if (!poses[i].face) continue;
      const Vec3 e = face_up_vector(*poses[i].face);
      const Vec3 t1 = e.unitOrthogonal(), t2 = e.cross(t1);
      // Across the face, the noise of the axes lying horizontal (not the radial one's).
      for (const Vec3& t : {t1, t2}) add(t, d, t.dot(c), std::sqrt(t.dot(tangential_cov[i] * t) + tilt_var));
    }
    // Prior on the cross terms, by forward differences (they depend on A only).
    const Vec3 cross = cross_terms(a);
    Eigen::Matrix<double, 3, 12> jac = Eigen::Matrix<double, 3, 12>::Zero();
    for (int k = 0; k < 9; ++k) {
      Mat3 ak = a;
      ak(k / 3, k % 3) += step[k];
      jac.col(k) = (cross_terms(ak) - cross) / step[k];
    }
    for (int t = 0; t < 3; ++t) ne.add(jac.row(t) / kTypicalNonorthogonality_rad, cross[t] / kTypicalNonorthogonality_rad);
    ne.symmetrise();
    return std::isfinite(ne.cost);
  };
  LeastSquaresOptions opt;
  opt.s2_floor = 1.0;
  auto fit = levenberg_marquardt(x0, normal_equations, "accelerometer fit", opt);
  if (!fit) return fit.error();
  if (fit->rank_deficient)
    return make_error("posesClustered", "the static poses do not determine the accelerometer's parameters",
                      "capture the six faces x+ .. z-: every case axis up and down once");
  auto to_params = [&unpack_x](const Eigen::VectorXd& x) {
    Mat3 a;
    Vec3 b;
    unpack_x(x, a, b);
    return pack(from_gain_matrix(a.inverse(), b));
  };
  out.params = unpack(to_params(fit->x));
  out.cov = propagate(to_params, fit->x, fit->covariance, step);
  out.s2 = fit->s2;
  return out;
}

}  // namespace

Result<Solution> solve_best_accel(const CalibrationRun& run, const BestContext& ctx) {
  const SensorKind sensor = run.sensor;
  if (sensor != SensorKind::LnAccel && sensor != SensorKind::WrAccel)
    return make_error("wrongSensor", "the accelerometer solver was given a run of another sensor");
  const auto ds = best::datasheet(run.device, sensor);
  if (!ds)
    return make_error("unknownSensor",
                      fmt::format("no datasheet parameters for the {} of this device", sensors::sensor_display_name(sensor)),
                      "check the device's chips and range");
  const double g = ctx.gravity_mps2 > 0 ? ctx.gravity_mps2 : kStandardGravity;
  std::vector<Warning> warnings;

  // 1. Static poses.
  const auto noise = best::static_step_noise(run, sensor);
  std::vector<Pose> poses;
  add_poses(run, sensor, noise, poses, warnings, true);
  std::size_t extra_from_related = 0;
  for (const CalibrationRun* rel : ctx.related_runs) {
    if (!rel || rel == &run) continue;
    if (!rel->device.id.empty() && !run.device.id.empty() && rel->device.id != run.device.id) continue;
    if (rel->device.range_of(sensor) != run.device.range_of(sensor)) continue;  // other counts scale
    const std::size_t before = poses.size();
    auto rel_noise = best::static_step_noise(*rel, sensor);
    if (!rel_noise) rel_noise = noise;
    add_poses(*rel, sensor, rel_noise, poses, warnings, false);
    extra_from_related += poses.size() - before;
  }
  pool_noise(poses);
  std::size_t face_count = 0;
  for (const auto& p : poses) face_count += p.face ? 1 : 0;
  if (poses.size() < kMinPoses)
    return make_error("tooFewPoses",
                      fmt::format("{} static poses were found; the accelerometer fit needs at least {}", poses.size(),
                                  kMinPoses),
                      "capture the six faces x+ .. z- (and preferably 6 or more 'pose' steps at tilted attitudes)");

  // 2. Sphere-constraint fit over the pose means, starting from the datasheet shape.
  const Mat3 m0_inv = ds->gain_matrix().inverse();
  const Mat3 q0 = best::orthogonal_factor(m0_inv);
  const Mat3 t0 = q0.transpose() * m0_inv;
  const double det_sign = q0.determinant() < 0 ? -1.0 : 1.0;
  std::vector<Vec3> means;
  for (const auto& p : poses) means.push_back(p.mean);
  auto start = fit_sphere_with_shape(means, t0);
  if (!start)
    return make_error("posesClustered", "the static poses do not span enough directions to fit a sphere",
                      "capture the six faces x+ .. z-: every case axis up and down once");

  // Weights: inverse variance of each mean's radial component (m/s²), from its own scatter.
  std::vector<double> weights;
  for (const auto& p : poses) {
    const Mat3 tg = start->shape * g;
    const Vec3 dir = tg * (p.mean - start->center);
    const Vec3 d = dir.norm() > 0 ? Vec3(dir.normalized()) : Vec3::UnitZ();
    const Vec3 var = p.variance.cwiseMax(Vec3::Constant(1.0 / 12.0));  // at least quantisation
    const double radial_var = d.dot(tg * var.asDiagonal() * tg.transpose() * d) / double(p.n);
    weights.push_back(1.0 / std::max(radial_var, 1e-18));
  }
  EllipsoidFitOptions opt;
  opt.radius = g;
  opt.weights = weights;
  opt.s2_floor = 1.0;
  // The cross terms of T show only in poses between the axes: six faces measured twice (a face
  // run's stills offered to the other accelerometer) leave them free, and a 9-parameter fit
  // of them goes wrong by degrees (faceMismatch on 1 solve in 100, measured).
  std::vector<Vec3> attitudes;
  for (const auto& m : means) {
    const Vec3 d = start->shape * (m - start->center);
    if (!(d.norm() > 0)) continue;
    if (std::none_of(attitudes.begin(), attitudes.end(),
                     [&d](const Vec3& a) { return angle_between_deg(a, d) < kDistinctAttitude_deg; }))
      attitudes.push_back(d);
  }
  const std::size_t distinct_attitudes = attitudes.size();
  EllipsoidModel model = distinct_attitudes >= kFullModelMinPoses ? EllipsoidModel::Full : EllipsoidModel::Diagonal;
  auto fit = refine_ellipsoid(means, *start, model, opt);
  if (model == EllipsoidModel::Full && (!fit || fit->lsq.rank_deficient)) {
    model = EllipsoidModel::Diagonal;
    fit = refine_ellipsoid(means, *start, model, opt);
  }
  if (!fit) return fit.error();
  if (fit->lsq.rank_deficient)
    return make_error("posesClustered", "the static poses do not determine offset and gains of every axis",
                      "capture the six faces x+ .. z-: every case axis up and down once");
  if (model == EllipsoidModel::Diagonal)
    warnings.push_back(warning(
        "fewPoses",
        face_count == 6
            ? fmt::format("{} distinct static attitudes are too few to measure the non-orthogonality of the "
                          "axes; it comes from the directions of the six faces, as well as they were placed (1 deg "
                          "of tilt costs about 0.5 % of g)",
                          distinct_attitudes)
            : fmt::format("{} distinct static attitudes fix offsets and gains; the non-orthogonality of the axes "
                          "(typically 0.5 deg, up to about 0.4 % of g) is only estimated from the face directions, "
                          "as well as they were placed",
                          distinct_attitudes),
        fmt::format("add at least {} 'pose' steps at tilted attitudes (corners and edges down)",
                    kFullModelMinPoses - distinct_attitudes)));
  const Ellipsoid& ell = fit->ellipsoid;  // |T(u - b)| = g, T in m/s² per count

  // 3. Rotation to the case frame from the faces.
  std::vector<Vec3> from, to;
  std::vector<double> fw;
  Mat3 face_span = Mat3::Zero();
  for (const auto& p : poses) {
    if (!p.face) continue;
    from.push_back(ell.apply(p.mean));
    to.push_back(face_up_vector(*p.face) * g);
    fw.push_back(1.0);
    face_span += to.back() * to.back().transpose();
  }
  // Weak pseudo-observations of the datasheet orientation decide what the faces leave open.
  for (int k = 0; k < 3; ++k) {
    from.push_back(q0.transpose() * Vec3::Unit(k) * g);
    to.push_back(Vec3::Unit(k) * g);
    fw.push_back(1e-6);
  }
  Eigen::SelfAdjointEigenSolver<Mat3> span_eig(face_span / (g * g));
  const bool faces_fix_rotation = span_eig.eigenvalues()[1] > 0.5;  // two non-parallel faces
  const Mat3 q = best::weighted_kabsch(from, to, fw, det_sign);
  if (face_count == 0)
    warnings.push_back(warning("noFaceReference",
                               "no face steps: the axes are oriented as the datasheet says, not measured",
                               "capture the six faces x+ .. z- so the axes are aligned with the case"));
  else if (!faces_fix_rotation)
    warnings.push_back(warning("fewFaces",
                               "the faces captured lie along one axis, so the rotation about it is the datasheet's",
                               "capture faces of at least two different axes, preferably all six"));
  else if (face_count < 6)
    warnings.push_back(warning("missingFace",
                               fmt::format("{} of the 6 faces were captured; the alignment averages fewer placements",
                                           face_count),
                               "capture all six faces x+ .. z-"));

  // Face residuals: norm and direction; a face far off is a user mistake, refused.
  Mat3 rot_info = Mat3::Identity() / (kOrientationPrior_rad * kOrientationPrior_rad);
  std::vector<std::pair<std::string, Vec3>> face_vectors;
  for (const auto& p : poses) {
    if (!p.face) continue;
    const Vec3 c = q * ell.apply(p.mean);
    const Vec3 up = face_up_vector(*p.face);
    const double off_deg = angle_between_deg(c, up);
    if (faces_fix_rotation && off_deg > kFaceMismatch_deg) {
      int best_axis = 0;
      for (int k = 1; k < 6; ++k)
        if (face_up_vector(kAllFaces[k]).dot(c) > face_up_vector(kAllFaces[best_axis]).dot(c)) best_axis = k;
      return make_error("faceMismatch",
                        fmt::format("step {} does not fit the other faces: the device seems to have had {} up "
                                    "({:.0f} deg off)",
                                    p.label, face_name(kAllFaces[best_axis]), off_deg),
                        fmt::format("redo {} with the case's {} axis pointing straight up", p.label,
                                    face_name(*p.face)));
    }
    face_vectors.emplace_back(p.label, c);
  }
  // With offsets and gains only, the cross-axis terms come from the face directions: each
  // opposite pair's mean direction shows the coupling, its difference shows the placement
  // scatter alone. The coupling is shrunk towards zero against its typical size.
  Vec3 cross = Vec3::Zero(), cross_var = Vec3::Zero();  // symmetric terms xy, xz, yz (rad)
  std::optional<double> placement_rad;
  if (model == EllipsoidModel::Diagonal) {
    std::array<std::optional<Vec3>, 3> pair_mean;
    double diff_ss = 0;
    int pairs = 0;
    for (int k = 0; k < 3; ++k) {
      const Vec3* plus = nullptr;
      const Vec3* minus = nullptr;
      for (const auto& [label, c] : face_vectors) {
        if (label == face_name(kAllFaces[2 * k])) plus = &c;
        if (label == face_name(kAllFaces[2 * k + 1])) minus = &c;
      }
      if (!plus || !minus) continue;
      const Vec3 up = plus->normalized(), down = Vec3(-*minus).normalized();
      const Vec3 e = Vec3::Unit(k);
      const Vec3 diff = up - down;
      diff_ss += (diff - e * diff.dot(e)).squaredNorm();
      pair_mean[std::size_t(k)] = Vec3(0.5 * (up + down));
      ++pairs;
    }
    placement_rad = pairs >= 2 ? std::sqrt(diff_ss / (4.0 * pairs)) : kPlacementPrior_rad;
    const double prior = kTypicalNonorthogonality_rad * kTypicalNonorthogonality_rad;
    const int idx[3][2] = {{0, 1}, {0, 2}, {1, 2}};
    for (int t = 0; t < 3; ++t) {
      const int i = idx[t][0], j = idx[t][1];
      double sum = 0;
      int n = 0;
      if (pair_mean[std::size_t(i)]) sum += (*pair_mean[std::size_t(i)])[j], ++n;
      if (pair_mean[std::size_t(j)]) sum += (*pair_mean[std::size_t(j)])[i], ++n;
      if (n == 0) {
        cross_var[t] = prior;
        continue;
      }
      const double meas_var = *placement_rad * *placement_rad / (2.0 * n);
      const double shrink = prior / (prior + meas_var);
      cross[t] = shrink * sum / n;
      cross_var[t] = prior * meas_var / (prior + meas_var);
    }
  }
  auto cross_matrix = [](const Vec3& c) {
    Mat3 s = Mat3::Zero();
    s(0, 1) = s(1, 0) = c[0];
    s(0, 2) = s(2, 0) = c[1];
    s(1, 2) = s(2, 1) = c[2];
    return s;
  };
  const Mat3 decouple = Mat3::Identity() - cross_matrix(cross);

  double tangential_ss = 0;
  for (const auto& [label, c] : face_vectors) {
    const Vec3 cc = decouple * c;
    const Vec3 up = face_up_vector(*parse_face(label));
    tangential_ss += (cc - up * cc.dot(up)).squaredNorm();
  }
  const double tangential_dof = 2.0 * double(face_vectors.size()) - 3.0;
  const double s2_tangential = placement_rad ? (*placement_rad * g) * (*placement_rad * g)
                               : tangential_dof >= 3 ? tangential_ss / tangential_dof
                                                     : (kPlacementPrior_rad * g) * (kPlacementPrior_rad * g);
  for (const auto& [label, c] : face_vectors) {
    const Mat3 j = best::skew(c);
    rot_info += j.transpose() * j / std::max(s2_tangential, 1e-30);
  }
  const Mat3 cov_rotation = rot_info.inverse();

  // Output in the Shimmer form and its covariance: x = (ellipsoid, rotation, cross terms).
  const EllipsoidVector ev = to_vector(ell);
  auto to_params = [&q, &cross_matrix](const Eigen::VectorXd& x) {
    const Ellipsoid e = from_vector(x.head<9>());
    const Mat3 minv = (Mat3::Identity() - cross_matrix(x.segment<3>(12))) * rotation_from_vector(x.segment<3>(9)) *
                      q * e.shape;
    return pack(from_gain_matrix(minv.inverse(), e.center));
  };
  Eigen::VectorXd x(15);
  x << ev, Vec3::Zero(), cross;
  Eigen::MatrixXd cov_x = Eigen::MatrixXd::Zero(15, 15);
  cov_x.topLeftCorner<9, 9>() = fit->covariance;
  cov_x.block<3, 3>(9, 9) = cov_rotation;
  cov_x.block<3, 3>(12, 12) = cross_var.asDiagonal();
  Eigen::VectorXd step(15);
  const double tscale = ell.shape.diagonal().cwiseAbs().mean();
  for (int i = 0; i < 6; ++i) step[i] = 1e-6 * tscale;
  for (int i = 6; i < 9; ++i) step[i] = 1e-4;
  for (int i = 9; i < 15; ++i) step[i] = 1e-7;
  ParameterCovariance cov = propagate(to_params, x, cov_x, step);
  CalibrationParameters params = unpack(to_params(x));
  Mat3 axes_rotation = q;

  // Six faces: the fit with the faces known replaces the ellipsoid's (the same poses, and the
  // faces' directions as well); without all six the ellipsoid fit stands.
  const auto dirs = fibonacci_sphere(200);
  std::optional<FaceFit> face_fit;
  if (face_vectors.size() == 6) {
    std::array<const Pose*, 6> face_pose{};
    for (const auto& p : poses)
      if (p.face)
        face_pose[std::size_t(std::find(std::begin(kAllFaces), std::end(kAllFaces), *p.face) - std::begin(kAllFaces))] =
            &p;
    std::vector<double> radial_var;
    for (double w : weights) radial_var.push_back(1.0 / w);
    // (Should it fail, the ellipsoid fit, which did not, stands.)
    if (auto f = fit_with_faces(poses, radial_var, face_pose, g); f) {
      face_fit = *f;
      params = face_fit->params;
      cov = face_fit->cov;
      placement_rad = face_fit->placement_rad;
      axes_rotation = best::orthogonal_factor(params.gain_matrix().inverse());
    }
  }
  const bool from_faces = face_fit.has_value();
  if (auto v = validate(params); !v) return v.error();
  auto calibrator = Calibrator::create(params);
  if (!calibrator) return calibrator.error();

  Solution sol;
  sol.sensor = sensor;
  sol.method = Method::Best;
  sol.parameters = params;
  sol.output_unit = "m/s^2";
  sol.uncertainty = uncertainty_from(cov);

  const auto pred = predict_vector_errors(params, cov, g, dirs);
  sol.add_figure("predicted_norm_error_rms_pct", pred.norm_rms_pct, "%",
                 "predicted calibrated |g| error, RMS over all orientations (% of g)");
  sol.add_figure("predicted_direction_error_rms_deg", pred.direction_rms_deg, "deg",
                 "predicted direction error against the case axes, RMS over all orientations");
  double res_ss = 0;
  for (const auto& p : poses) {
    const double e = (calibrator->apply(p.mean).norm() - g) / g * 100.0;
    res_ss += e * e;
  }
  sol.add_figure("residual_norm_rms_pct", std::sqrt(res_ss / double(poses.size())), "%",
                 "RMS of |g| misfit over the static poses used (% of g)");
  for (const auto& p : poses) {
    if (!p.face) continue;
    const std::string& label = p.label;
    const auto f = p.face;
    const Vec3 c = calibrator->apply(p.mean);
    sol.add_figure(fmt::format("face_{}_norm_error_pct", label), (c.norm() - g) / g * 100.0, "%",
                   fmt::format("calibrated |g| error on face {}", label));
    sol.add_figure(fmt::format("face_{}_direction_deg", label), angle_between_deg(c, face_up_vector(*f)), "deg",
                   fmt::format("angle between face {} as calibrated and its case axis (placement)", label));
  }
  if (!face_vectors.empty())
    sol.add_figure("face_placement_rms_deg",
                   placement_rad ? *placement_rad * kDegPerRad
                                 : std::sqrt(tangential_ss / double(face_vectors.size())) / g * kDegPerRad,
                   "deg", "RMS tilt of the faces relative to the fitted axes (how well they were placed)");
  sol.add_figure("pose_count", double(poses.size()), "", "static poses used");
  sol.add_figure("face_count", double(face_count), "", "faces used for the alignment");
  sol.add_figure("related_pose_count", double(extra_from_related), "", "static poses taken from related runs");
  sol.add_figure("model_parameters", from_faces ? 12.0 : double(parameter_count(model)), "",
                 "parameters fitted: 12 = offset and gain matrix with the six faces known; 9 = offset, gains and "
                 "non-orthogonality (ellipsoid); 6 = offset and gains");
  const double to_datasheet = rotation_angle_deg(axes_rotation * q0.transpose());
  sol.add_figure("rotation_from_datasheet_deg", to_datasheet, "deg",
                 "rotation between the fitted axes and the datasheet orientation");
  if (to_datasheet > kUnexpectedOrientation_deg && faces_fix_rotation)
    warnings.push_back(warning(
        "unexpectedOrientation",
        fmt::format("the fitted axes are {:.0f} deg away from the datasheet orientation", to_datasheet),
        "fine if you use your own axis convention; otherwise check that each face step had the named axis up"));

  const double fit_s2 = from_faces ? face_fit->s2 : fit->lsq.s2;
  if (fit_s2 > kPoorFitS2)
    warnings.push_back(warning(
        "poorFit",
        fmt::format("the static poses disagree by {:.3f} % of g RMS, {:.0f} times more than their noise explains",
                    std::sqrt(res_ss / double(poses.size())), std::sqrt(fit_s2)),
        "hold the device still on a steady surface during every static step and repeat the worst ones"));
  if (pred.norm_rms_pct > kRefuseNormErrorPct)
    return make_error("poorAccuracy",
                      fmt::format("the calibration would leave a |g| error of about {:.1f} % RMS", pred.norm_rms_pct),
                      "capture the six faces and at least 6 'pose' steps spread over all directions");
  if (pred.norm_rms_pct > kWarnNormErrorPct)
    warnings.push_back(warning("poorAccuracy",
                               fmt::format("predicted |g| error {:.2f} % RMS (best achievable about 0.01 %)",
                                           pred.norm_rms_pct),
                               "add 'pose' steps at tilted attitudes spread over all directions"));
  sol.warnings = std::move(warnings);
  return sol;
}

}  // namespace shimmercal::calibration
