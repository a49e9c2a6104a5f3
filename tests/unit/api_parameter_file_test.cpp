// Pure pieces of params.exportIni / importIni (api/parameter_file_methods.hpp): the suggested
// file name and where a parameter file message points.
#include <gtest/gtest.h>

#include "api/parameter_file_methods.hpp"

namespace shimmercal::api {
namespace {

std::chrono::system_clock::time_point day(int y, unsigned m, unsigned d) {
  return std::chrono::sys_days(std::chrono::year(y) / std::chrono::month(m) / std::chrono::day(d)) +
         std::chrono::hours(23);
}

TEST(ParameterFileName, DeviceNameSensorAndUtcDateFileNameSafe) {
  const auto t = day(2026, 12, 20);
  EXPECT_EQ(suggested_parameter_file_name("Shimmer-A1B2", std::nullopt, t), "Shimmer-A1B2_2026-12-20.ini");
  EXPECT_EQ(suggested_parameter_file_name("Shimmer-A1B2", SensorKind::Gyro, t), "Shimmer-A1B2_gyro_2026-12-20.ini");
  EXPECT_EQ(suggested_parameter_file_name("00:06:66:42:24:18", std::nullopt, t), "00_06_66_42_24_18_2026-12-20.ini");
  EXPECT_EQ(suggested_parameter_file_name("tty:///dev/pts/3", std::nullopt, t), "tty_dev_pts_3_2026-12-20.ini");
  EXPECT_EQ(suggested_parameter_file_name("../../etc/passwd", std::nullopt, t), "etc_passwd_2026-12-20.ini");
  EXPECT_EQ(suggested_parameter_file_name("Lab #3 (left)", std::nullopt, t), "Lab_3_left_2026-12-20.ini");
  EXPECT_EQ(suggested_parameter_file_name("", std::nullopt, t), "shimmer_2026-12-20.ini");
}

TEST(ParameterFileLocation, LineSectionAndKeyOfAMessage) {
  auto at = parameter_file_location("line 11: [lnAccel ±2 g] sensitivity: the sensitivity of axis y is zero");
  EXPECT_EQ(at.line, 11u);
  EXPECT_EQ(at.section, "lnAccel ±2 g");
  EXPECT_EQ(at.key, "sensitivity");
  at = parameter_file_location("line 9: [lnAccel ±4 g]: the KXTC9-2050 low-noise accelerometer has no ±4 g range");
  EXPECT_EQ(at.line, 9u);
  EXPECT_EQ(at.section, "lnAccel ±4 g");
  EXPECT_EQ(at.key, "");
  at = parameter_file_location("line 3: [device] hardware: the file is for a Shimmer2r, the device is a Shimmer3");
  EXPECT_EQ(at.key, "hardware");
  at = parameter_file_location("line 4: \"x\" has no key before '='");
  EXPECT_EQ(at.line, 4u);
  EXPECT_EQ(at.section, "");
  at = parameter_file_location("the file has no parameters for the gyroscope");
  EXPECT_EQ(at.line, 0u);
}

}  // namespace
}  // namespace shimmercal::api
