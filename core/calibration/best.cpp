#include "core/calibration/best.hpp"

#include <algorithm>
#include <cmath>

#include "core/calibration/best_accel.hpp"
#include "core/calibration/best_gyro.hpp"
#include "core/calibration/best_mag.hpp"

namespace shimmercal::calibration {
namespace {

// Last line of defence: no NaN or infinity leaves core, whatever a solver missed.
bool all_finite(const Solution& s) {
  const auto& p = s.parameters;
  if (!p.offset.allFinite() || !p.sensitivity.allFinite() || !p.alignment.allFinite()) return false;
  if (s.uncertainty && (!s.uncertainty->offset_sd.allFinite() || !s.uncertainty->sensitivity_sd.allFinite() ||
                        !s.uncertainty->alignment_sd.allFinite()))
    return false;
  return std::all_of(s.quality.begin(), s.quality.end(), [](const QualityFigure& q) { return std::isfinite(q.value); });
}

}  // namespace

Result<Solution> solve_best(const CalibrationRun& run, const BestContext& ctx) {
  auto solve = [&]() -> Result<Solution> {
    switch (run.sensor) {
      case SensorKind::LnAccel:
      case SensorKind::WrAccel: return solve_best_accel(run, ctx);
      case SensorKind::Gyro: return solve_best_gyro(run, ctx);
      case SensorKind::Mag: return solve_best_mag(run, ctx);
    }
    return make_error("unknownSensor", "unknown sensor kind");
  };
  auto sol = solve();
  if (sol && !all_finite(*sol))
    return make_error("degenerateData", "the calibration produced a non-finite number",
                      "the data is degenerate; repeat the calibration steps");
  return sol;
}

}  // namespace shimmercal::calibration
