// The directly written stream.data text (StreamDataText, api::append_json_number) against
// what serialising the same json object gives: byte for byte, for the numbers streams carry
// (raw counts, calibrated values rounded to 4 decimals, t0 in s) and the edge cases.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "api/jsonrpc.hpp"
#include "daemon/device_publisher.hpp"

namespace shimmercal::daemon {
namespace {

using nlohmann::json;

std::string written(double v) {
  std::string out;
  api::append_json_number(out, v);
  return out;
}

TEST(StreamDataText, NumbersAreWrittenAsNlohmannWritesThem) {
  const double tiny = std::numeric_limits<double>::denorm_min();
  for (const double v : {0.0, -0.0, 1.0, -1.0, 512.0, 0.5, 0.1, 0.0001, -0.0001, 0.00012, 9.9e-5, 1e-5, 1e-300, tiny,
                         123456789012345.0, 999999999999999.9, 1e15, 1e16, 1.5e300, 32767.0, -32768.0, 9.8012, -0.0012,
                         1.0 / 3.0, 2.0 / 3.0, 1e-4 * 3, 0.30000000000000004, 1000.0, -65535.0, 1e14, -1e14,
                         99999999999999.0, -999999999999999.0, 4503599627370496.0, 1e15 - 1, -(1e15 - 1), 2.5e15}) {
    EXPECT_EQ(written(v), api::to_text(json(v))) << v;
  }
  // NaN and infinities as nlohmann writes them (null), although none should reach here.
  EXPECT_EQ(written(std::nan("")), "null");
  EXPECT_EQ(written(std::numeric_limits<double>::infinity()), "null");
}

TEST(StreamDataText, StreamNumbersMatchOverManyRandomValues) {
  std::mt19937_64 rng(7);
  std::uniform_int_distribution<int> counts(-32768, 65535);
  std::uniform_real_distribution<double> calibrated(-2500.0, 2500.0);
  std::uniform_int_distribution<uint64_t> ticks(0, uint64_t(1) << 40);
  for (int i = 0; i < 100000; ++i) {
    const double raw = counts(rng);
    const double cal = std::round(calibrated(rng) * 1e4) / 1e4;
    const double small = std::round(calibrated(rng) * 1e-3 * 1e4) / 1e4;
    const double nine_digits = std::round(calibrated(rng) * 10 * 1e4) / 1e4;
    const double eleven_digits = std::round(calibrated(rng) * 1000 * 1e4) / 1e4;
    const double t0 = double(ticks(rng)) / 32768.0;
    const double any = calibrated(rng);
    for (const double v : {raw, cal, small, nine_digits, eleven_digits, t0, any})
      ASSERT_EQ(written(v), api::to_text(json(v))) << v;
  }
}

TEST(StreamDataText, BatchIsTheSerialisedObject) {
  const std::vector<api::StreamChannel> channels{{"lnAccelX", "m/s\u00b2"}, {"lnAccelY", "m/s\u00b2"}, {"lnAccelZ", "m/s\u00b2"},
                                                 {"gyroX", "deg/s"},       {"gyroY", "deg/s"},       {"gyroZ", "deg/s"}};
  const StreamDataText text("shimmer-\"A\"", "calibrated", channels);
  const std::vector<double> values{9.8012, -0.0012, 0.0, 12.5, -250.0, 0.0001, 1.0, 2.0, 3.0, -4.0, 5.5, -0.0};
  json samples = json::array();
  for (std::size_t r = 0; r < 2; ++r) {
    json row = json::array();
    for (std::size_t c = 0; c < 6; ++c) row.push_back(values[r * 6 + c]);
    samples.push_back(row);
  }
  json names = json::array(), units = json::array();
  for (const auto& c : channels) {
    names.push_back(c.name);
    units.push_back(c.unit);
  }
  const json expected{{"device", "shimmer-\"A\""}, {"kind", "calibrated"}, {"seq", 42},       {"t0", 1234.000030517578125},
                      {"rate_hz", 512.0},          {"lost", 3},            {"channels", names}, {"units", units},
                      {"samples", samples}};
  EXPECT_EQ(text.batch(42, 1234.000030517578125, 512.0, 3, values), api::to_text(expected));
  EXPECT_EQ(json::parse(text.batch(1, 0.0, 51.2, 0, {})), (json{{"device", "shimmer-\"A\""}, {"kind", "calibrated"},
                                                                {"seq", 1}, {"t0", 0.0}, {"rate_hz", 51.2}, {"lost", 0},
                                                                {"channels", names}, {"units", units},
                                                                {"samples", json::array()}}));
}

}  // namespace
}  // namespace shimmercal::daemon
