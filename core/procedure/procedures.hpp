#pragma once
// The guided procedure of each sensor (design.md §3.4), built on Procedure (procedure.hpp):
//
// - AccelSixFaceProcedure (lnAccel, wrAccel): static steps x+ x- y+ y- z+ z- (+g = that axis
//   pointing up; the face is checked), "face" (whichever face is up, or one of a list,
//   recorded as that face) and any number of "pose" steps (any static attitude, for the
//   best-estimate fit).
// - GyroProcedure: static "stationary"; rotations rotate-x|y|z (one clockwise turn each) and
//   "multi-pose" (best estimate: static poses alternating with turns).
// - MagSphereProcedure: rotation "rotate-xyz" (live coverage, auto-end at the coverage target)
//   and static "pose" steps (dip alignment of the best-estimate solver).
#include <memory>

#include "core/procedure/procedure.hpp"

namespace shimmercal::procedure {

class AccelSixFaceProcedure final : public Procedure {
 public:
  // `accel` is LnAccel or WrAccel (make_procedure checks).
  AccelSixFaceProcedure(calibration::DeviceInfo device, SensorKind accel, ProcedureOptions options = {});
  std::span<const std::string_view> step_names() const override;
  std::span<const std::string_view> required_steps() const override;

 protected:
  std::unique_ptr<StepRunner> make_runner(std::string_view step, const StepArguments& args) const override;
  StepKind step_kind(std::string_view step) const override;
};

class GyroProcedure final : public Procedure {
 public:
  explicit GyroProcedure(calibration::DeviceInfo device, ProcedureOptions options = {});
  std::span<const std::string_view> step_names() const override;
  std::span<const std::string_view> required_steps() const override;

 protected:
  std::unique_ptr<StepRunner> make_runner(std::string_view step, const StepArguments& args) const override;
  StepKind step_kind(std::string_view step) const override;
};

class MagSphereProcedure final : public Procedure {
 public:
  explicit MagSphereProcedure(calibration::DeviceInfo device, ProcedureOptions options = {});
  std::span<const std::string_view> step_names() const override;
  std::span<const std::string_view> required_steps() const override;

 protected:
  std::unique_ptr<StepRunner> make_runner(std::string_view step, const StepArguments& args) const override;
  StepKind step_kind(std::string_view step) const override;
};

// The procedure of `sensor` for a device; unsupportedSensor when the hardware has no such
// sensor (e.g. a Shimmer2r's wide-range accelerometer).
Result<std::unique_ptr<Procedure>> make_procedure(SensorKind sensor, calibration::DeviceInfo device,
                                                  ProcedureOptions options = {});

}  // namespace shimmercal::procedure
