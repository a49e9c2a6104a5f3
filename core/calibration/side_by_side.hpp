#pragma once
// One run solved with several methods, results side by side: what `shimmercal solve
// --method both` prints and what history.resolve returns. One place decides which context
// each method gets (the magnetometer's alignment reference from a related accelerometer
// run, every related run offered to the best-estimate solvers).
#include <span>
#include <string>
#include <vector>

#include "core/calibration/solver.hpp"

namespace shimmercal::calibration {

struct MethodOutcome {
  Method method = Method::Shimmer;
  Result<Solution> solution;       // the solution, or why this method could not solve the run
  std::vector<std::string> notes;  // how the context was put together ("the related run is of device ...")
};

// Solves `run` with each method in turn. `related` are other runs of the same device (an
// accelerometer face run gives the magnetometer its alignment reference).
std::vector<MethodOutcome> solve_side_by_side(const CalibrationRun& run, std::span<const Method> methods,
                                              std::span<const CalibrationRun> related = {});

// The calibrated parameters of the alignment reference accelerometer
// (alignment_reference_sensor) from the first related run with face steps, solved with
// `method` (falling back to the Shimmer method); nullopt when no related run gives one.
std::optional<CalibrationParameters> alignment_reference_from(const CalibrationRun& run,
                                                              std::span<const CalibrationRun> related, Method method,
                                                              std::vector<std::string>& notes);

}  // namespace shimmercal::calibration
