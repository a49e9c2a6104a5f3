#pragma once
// The units of a sensor's parameters, next to every "parameters" the API gives and in every
// solution: {offset: "counts", sensitivity: "counts per m/s^2" (deg/s, Ga, or the local unit
// of a magnetometer solved in the field's own units), alignment: "unitless ..."}.
// `output_unit` is the unit the parameters calibrate to; empty: the sensor's natural one.
#include <nlohmann/json_fwd.hpp>
#include <string_view>

#include "core/sensors/sensors.hpp"

namespace shimmercal::formats {

nlohmann::json parameter_units_json(sensors::SensorKind sensor, std::string_view output_unit = {});

}  // namespace shimmercal::formats
