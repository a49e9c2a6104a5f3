#include "core/procedure/procedures.hpp"

#include <fmt/format.h>

#include "core/calibration/errors.hpp"
#include "core/procedure/gyro_steps.hpp"
#include "core/procedure/sphere_step.hpp"
#include "core/procedure/static_step.hpp"

namespace shimmercal::procedure {
namespace {

constexpr std::string_view kAccelSteps[] = {"x+", "x-", "y+", "y-", "z+", "z-", "pose", calibration::kAnyFaceStep};
constexpr std::string_view kGyroSteps[] = {"stationary", "rotate-x", "rotate-y", "rotate-z", "multi-pose"};
constexpr std::string_view kMagSteps[] = {"rotate-xyz", "pose"};

}  // namespace

AccelSixFaceProcedure::AccelSixFaceProcedure(calibration::DeviceInfo device, SensorKind accel, ProcedureOptions options)
    : Procedure(std::move(device), accel, std::move(options)) {}

std::span<const std::string_view> AccelSixFaceProcedure::step_names() const { return kAccelSteps; }
std::span<const std::string_view> AccelSixFaceProcedure::required_steps() const {
  return std::span(kAccelSteps).first(6);
}
StepKind AccelSixFaceProcedure::step_kind(std::string_view) const { return StepKind::Static; }
std::unique_ptr<StepRunner> AccelSixFaceProcedure::make_runner(std::string_view step, const StepArguments& args) const {
  if (step == calibration::kAnyFaceStep) return make_any_face_step(options().static_window_s, args.faces);
  return make_static_step(std::string(step), {options().static_window_s, calibration::parse_face(step)});
}

GyroProcedure::GyroProcedure(calibration::DeviceInfo device, ProcedureOptions options)
    : Procedure(std::move(device), SensorKind::Gyro, std::move(options)) {}

std::span<const std::string_view> GyroProcedure::step_names() const { return kGyroSteps; }
std::span<const std::string_view> GyroProcedure::required_steps() const { return std::span(kGyroSteps).first(4); }
StepKind GyroProcedure::step_kind(std::string_view step) const {
  return step == "stationary" ? StepKind::Static : StepKind::Rotation;
}
std::unique_ptr<StepRunner> GyroProcedure::make_runner(std::string_view step, const StepArguments&) const {
  if (step == "stationary") return make_static_step(std::string(step), {options().stationary_window_s, std::nullopt});
  if (step == "multi-pose") return make_multi_pose_step();
  return make_turn_step(step.back() - 'x');
}

MagSphereProcedure::MagSphereProcedure(calibration::DeviceInfo device, ProcedureOptions options)
    : Procedure(std::move(device), SensorKind::Mag, std::move(options)) {}

std::span<const std::string_view> MagSphereProcedure::step_names() const { return kMagSteps; }
std::span<const std::string_view> MagSphereProcedure::required_steps() const { return std::span(kMagSteps).first(1); }
StepKind MagSphereProcedure::step_kind(std::string_view step) const {
  return step == "pose" ? StepKind::Static : StepKind::Rotation;
}
std::unique_ptr<StepRunner> MagSphereProcedure::make_runner(std::string_view step, const StepArguments&) const {
  if (step == "pose") return make_static_step(std::string(step), {options().static_window_s, std::nullopt});
  return make_sphere_step();
}

Result<std::unique_ptr<Procedure>> make_procedure(SensorKind sensor, calibration::DeviceInfo device,
                                                  ProcedureOptions options) {
  if (!device.chips.of(sensor))
    return make_error(calibration::codes::kUnsupportedSensor,
                      fmt::format("the {} has no {}", sensors::hardware_name(device.hardware),
                                  sensors::sensor_display_name(sensor)),
                      "choose a sensor the device has");
  switch (sensor) {
    case SensorKind::LnAccel:
    case SensorKind::WrAccel:
      return std::unique_ptr<Procedure>(std::make_unique<AccelSixFaceProcedure>(std::move(device), sensor, std::move(options)));
    case SensorKind::Gyro:
      return std::unique_ptr<Procedure>(std::make_unique<GyroProcedure>(std::move(device), std::move(options)));
    case SensorKind::Mag:
      return std::unique_ptr<Procedure>(std::make_unique<MagSphereProcedure>(std::move(device), std::move(options)));
  }
  return make_error(calibration::codes::kUnsupportedSensor, "unknown sensor");
}

}  // namespace shimmercal::procedure
