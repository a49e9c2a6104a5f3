#include "core/calibration/run.hpp"

namespace shimmercal::calibration {

std::string_view face_name(Face f) {
  constexpr std::string_view kNames[] = {"x+", "x-", "y+", "y-", "z+", "z-"};
  return kNames[static_cast<std::size_t>(f)];
}

std::optional<Face> parse_face(std::string_view step) {
  for (Face f : kAllFaces)
    if (face_name(f) == step) return f;
  return std::nullopt;
}

bool is_step_name(std::string_view step) {
  for (auto name : kStepNames)
    if (name == step) return true;
  return false;
}

Vec3 face_up_vector(Face f) {
  const auto i = static_cast<int>(f);
  Vec3 v = Vec3::Zero();
  v[i / 2] = (i % 2 == 0) ? 1.0 : -1.0;
  return v;
}

Face closest_face(const Vec3& up) {
  Face best = Face::XPlus;
  double best_dot = -2;
  const Vec3 u = up.normalized();
  for (Face f : kAllFaces) {
    const double d = face_up_vector(f).dot(u);
    if (d > best_dot) {
      best_dot = d;
      best = f;
    }
  }
  return best;
}

void StepCapture::push(const ImuSample& sample) {
  for (std::size_t i = 0; i < series.size(); ++i)
    if (sample.raw[i]) series[i].push(sample.t_s, *sample.raw[i]);
}

Vec3 SensorSeries::mean() const {
  Vec3 s = Vec3::Zero();
  for (const auto& r : raw) s += to_vec3(r);
  return raw.empty() ? s : Vec3(s / double(raw.size()));
}

}  // namespace shimmercal::calibration
