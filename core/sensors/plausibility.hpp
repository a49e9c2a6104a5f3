#pragma once
// Plausibility of the parameters a device holds for one (sensor, range): a stored
// sensitivity far from the chip's datasheet value for that range is almost always another
// range's number in this range's slot (a firmware default generator indexing its table by the
// wrong code, a host writing to the wrong slot), not a calibration. Such a set is flagged, so
// nobody uses it as if it were calibrated (docs/calibration.md, "Plausibility of stored
// parameters").
#include <optional>

#include "core/calibration/parameters.hpp"
#include "core/calibration/solution.hpp"
#include "core/sensors/sensors.hpp"

namespace shimmercal::sensors {

// The warning code of an implausible stored set.
inline constexpr const char* kImplausibleStoredParameters = "implausibleStoredParameters";

// Accepted ratio of a stored gain (sensitivity times the length of its alignment row) to the
// datasheet value of its range. Sensitivity
// tolerances of these chips are a few per cent (calibrations move them by up to about 10 %),
// while neighbouring ranges differ by a factor of 2 (accelerometers, gyroscopes): 1.5 either
// way accepts every calibration and flags every range mix-up of the inertial sensors.
inline constexpr double kPlausibleSensitivityFactor = 1.5;
// Magnetometers may be stored in counts per local field unit (the manual's sphere
// calibration), which is the datasheet gain times the local field, 0.22 to 0.67 Ga on Earth:
// their lower bound leaves room for the weakest field.
inline constexpr double kPlausibleLocalFieldMinGauss = 0.22;

// nullopt when the set is plausible for (sensor, chip, range code), or when there is nothing
// to compare with (unknown chip or range). Otherwise a warning naming the sensor, the range,
// the stored and the expected sensitivity.
std::optional<calibration::Warning> check_stored_plausibility(SensorKind sensor, Chip chip, uint8_t range_code,
                                                              const calibration::CalibrationParameters& stored);

}  // namespace shimmercal::sensors
