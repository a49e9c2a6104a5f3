#pragma once
// Every name sensors::parse_sensor_kind() accepts: the API names first, then the aliases
// ("accel": the low-noise accelerometer, the Shimmer2r's only one). Every sensor parameter
// of the API takes exactly these (api::sensor_schema); results always use the API name.
#include <string_view>

namespace shimmercal::sensors {

inline constexpr std::string_view kSensorNames[] = {"lnAccel", "wrAccel", "gyro", "mag", "accel"};

}  // namespace shimmercal::sensors
