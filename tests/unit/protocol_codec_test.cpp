// CommandEncoder validation, the 21-byte calibration block, the calibration dump, the
// capability table and the device model.
#include <gtest/gtest.h>

#include <algorithm>
#include <vector>

#include "core/protocol/calib_dump.hpp"
#include "core/protocol/calibration_block.hpp"
#include "core/protocol/commands.hpp"
#include "core/protocol/device_model.hpp"
#include "core/protocol/inquiry.hpp"

namespace shimmercal::protocol {
namespace {

using Bytes = std::vector<uint8_t>;
using sensors::Chip;
using sensors::Hardware;
using sensors::SensorKind;

DeviceDescription shimmer3(FirmwareVersion fw, uint8_t board_rev = 6) {
  return DeviceDescription::identify(Hardware::Shimmer3, fw, sensors::DaughterCard{31, board_rev, 0});
}
const FirmwareVersion kLas016{3, 0, 16, 0};
const FirmwareVersion kLas1{3, 1, 1, 2};
const FirmwareVersion kBtStream070{1, 0, 7, 0};
const FirmwareVersion kBtStream073{1, 0, 7, 3};

TEST(Capabilities, FollowTheJavaVersionCodes) {
  EXPECT_EQ(firmware_version_code(Hardware::Shimmer3, kBtStream070), 5);
  EXPECT_EQ(firmware_version_code(Hardware::Shimmer3, kBtStream073), 6);
  EXPECT_EQ(firmware_version_code(Hardware::Shimmer3, FirmwareVersion{3, 0, 13, 7}), 8);
  EXPECT_EQ(firmware_version_code(Hardware::Shimmer3, FirmwareVersion{3, 0, 13, 6}), 7);
  EXPECT_EQ(firmware_version_code(Hardware::Shimmer3, FirmwareVersion{3, 0, 5, 4}), 6);
  EXPECT_EQ(firmware_version_code(Hardware::Shimmer2r, FirmwareVersion{1, 1, 2, 0}), 1);
  EXPECT_EQ(firmware_version_code(Hardware::Shimmer2r, std::nullopt), 0);

  const auto bts070 = capabilities_of(Hardware::Shimmer3, kBtStream070);
  EXPECT_FALSE(bts070.three_byte_timestamp);  // the public 0.7.0 source sends 2 bytes
  EXPECT_FALSE(bts070.crc);
  EXPECT_TRUE(bts070.daughter_card_read);
  EXPECT_FALSE(bts070.keep_alive_command);
  EXPECT_TRUE(capabilities_of(Hardware::Shimmer3, kBtStream073).three_byte_timestamp);
  const auto v1 = capabilities_of(Hardware::Shimmer3, kLas1);
  EXPECT_TRUE(v1.nack_while_streaming);
  EXPECT_FALSE(v1.config_changes_while_streaming);
  const auto s2 = capabilities_of(Hardware::Shimmer2r, FirmwareVersion{1, 1, 2, 0});
  EXPECT_FALSE(s2.device_version_3f);
  EXPECT_FALSE(s2.in_stream_responses);
}

TEST(CommandEncoder, SamplingRatesTheDeviceCannotDoAreErrors) {
  const CommandEncoder s3(shimmer3(kLas016));
  EXPECT_EQ(s3.set_sampling_rate_hz(51.2)->bytes, (Bytes{0x05, 0x80, 0x02}));
  EXPECT_EQ(s3.set_sampling_rate_hz(100)->bytes, (Bytes{0x05, 0x48, 0x01}));  // 328 ticks = 99.9 Hz
  EXPECT_EQ(s3.set_sampling_rate_hz(1.0)->bytes, (Bytes{0x05, 0x00, 0x80}));  // 32768 ticks
  EXPECT_EQ(s3.set_sampling_rate_hz(4096)->bytes, (Bytes{0x05, 0x08, 0x00}));
  for (double bad : {0.0, -1.0, 0.4, 8192.0, 32768.0, std::nan("")}) {
    auto r = s3.set_sampling_rate_hz(bad);
    ASSERT_FALSE(r.ok()) << bad;
    EXPECT_EQ(r.error().code, "unsupportedRate");
  }
  // 0.4 Hz needs more than 65535 ticks; 8192 Hz is above LogAndStream's 4096 Hz.
  EXPECT_FALSE(s3.set_sampling_rate_raw(0).ok());
  EXPECT_FALSE(s3.set_sampling_rate_raw(7).ok());
  const CommandEncoder bts(shimmer3(kBtStream070));
  EXPECT_TRUE(bts.set_sampling_rate_raw(7).ok());  // BtStream has no 4096 Hz limit in its source

  const CommandEncoder s2(DeviceDescription::identify(Hardware::Shimmer2r, FirmwareVersion{1, 1, 2, 0}, {}));
  auto r = s2.set_sampling_rate_hz(50);  // 1024/50 = 20.48: nearest 51.2 Hz, 2.4 % off
  ASSERT_FALSE(r.ok());
  EXPECT_EQ(r.error().code, "unsupportedRate");
  EXPECT_NE(r.error().message.find("51.2"), std::string::npos);
  EXPECT_EQ(s2.set_sampling_rate_hz(1024)->bytes, (Bytes{0x05, 0x01}));
  EXPECT_FALSE(s2.set_sampling_rate_hz(1024.0 / 255).ok());  // 255 means "off"
  EXPECT_FALSE(s2.set_sampling_rate_raw(255).ok());
  EXPECT_FALSE(s2.set_sampling_rate_raw(300).ok());
}

TEST(CommandEncoder, RangesComeFromTheChipTables) {
  const CommandEncoder ahtr(shimmer3(kLas016, 6));
  // LSM303AHTR accel: codes 0,2,3,1 = 2/4/8/16 g; all four are valid codes.
  for (uint8_t code : {0, 1, 2, 3}) EXPECT_EQ(ahtr.set_range(SensorKind::WrAccel, code)->bytes, (Bytes{0x09, code}));
  EXPECT_EQ(ahtr.set_range(SensorKind::WrAccel, 4).error().code, "invalidRange");
  EXPECT_EQ(ahtr.set_range(SensorKind::Mag, 0).error().code, "fixedRange");  // AHTR mag: ±49.152 Ga only
  EXPECT_EQ(ahtr.get_range(SensorKind::Mag)->bytes, (Bytes{0x39}));
  EXPECT_EQ(ahtr.set_range(SensorKind::Gyro, 3)->bytes, (Bytes{0x49, 0x03}));
  EXPECT_EQ(ahtr.set_range(SensorKind::LnAccel, 0).error().code, "fixedRange");
  EXPECT_EQ(ahtr.get_range(SensorKind::Gyro)->response, (ResponseSpec{0x4A, 1}));

  const CommandEncoder dlhc(shimmer3(kLas016, 4));
  EXPECT_EQ(dlhc.set_range(SensorKind::Mag, 0).error().code, "invalidRange");  // DLHC gains 1..7
  EXPECT_EQ(dlhc.set_range(SensorKind::Mag, 7)->bytes, (Bytes{0x37, 0x07}));

  const CommandEncoder s2(DeviceDescription::identify(Hardware::Shimmer2r, FirmwareVersion{1, 1, 2, 0}, {}));
  EXPECT_EQ(s2.set_range(SensorKind::LnAccel, 3)->bytes, (Bytes{0x09, 0x03}));  // MMA7361 6 g
  EXPECT_EQ(s2.set_range(SensorKind::LnAccel, 1).error().code, "invalidRange");  // 2 g exists only on Shimmer2
  EXPECT_EQ(s2.set_range(SensorKind::WrAccel, 0).error().code, "sensorNotAvailable");
  EXPECT_EQ(s2.set_range(SensorKind::Gyro, 0).error().code, "fixedRange");
  EXPECT_EQ(s2.get_sampling_rate().response, (ResponseSpec{0x04, 1}));
  EXPECT_EQ(s2.get_all_calibration().response, (ResponseSpec{0x2D, 75}));
  EXPECT_EQ(s2.set_sensors(bitmap::kS2Accel | bitmap::kS2Gyro | bitmap::kS2Mag)->bytes, (Bytes{0x08, 0xE0, 0x00}));
  EXPECT_EQ(s2.set_sensors(0x10000).error().code, "invalidArgument");
  EXPECT_EQ(s2.keep_alive().bytes, (Bytes{0x03}));  // no 0x96 on Shimmer2r
  EXPECT_EQ(s2.set_crc_mode(CrcMode::OneByte).error().code, "commandNotSupported");
  EXPECT_EQ(s2.reset_calibration().error().code, "commandNotSupported");
}

TEST(CommandEncoder, CommandsCarryTheirFraming) {
  const DeviceDescription d = shimmer3(kLas016);
  const CommandEncoder enc(d);
  EXPECT_EQ(enc.inquiry().response, (ResponseSpec{0x02, 8, 6}));
  EXPECT_EQ(enc.get_calibration(SensorKind::Gyro)->bytes, (Bytes{0x16}));
  EXPECT_EQ(enc.get_calibration(SensorKind::Gyro)->response, (ResponseSpec{0x15, 21}));
  EXPECT_EQ(enc.get_calibration(SensorKind::WrAccel)->bytes, (Bytes{0x1C}));
  EXPECT_EQ(enc.get_calibration(SensorKind::LnAccel)->bytes, (Bytes{0x13}));
  EXPECT_EQ(enc.get_calibration(SensorKind::Mag)->bytes, (Bytes{0x19}));
  EXPECT_EQ(enc.get_calib_dump(128, 100)->bytes, (Bytes{0x9A, 100, 0x80, 0x00}));
  EXPECT_EQ(enc.get_calib_dump(0, 128)->response, (ResponseSpec{0x99, 3, 0}));
  EXPECT_EQ(enc.get_calib_dump(0, 129).error().code, "invalidArgument");
  EXPECT_EQ(enc.get_calib_dump(1000, 100).error().code, "invalidArgument");
  EXPECT_EQ(enc.get_infomem(0x100, 0x80)->bytes, (Bytes{0x8E, 0x80, 0x00, 0x01}));
  EXPECT_EQ(enc.get_infomem(500, 20).error().code, "invalidArgument");
  auto crc = enc.set_crc_mode(CrcMode::TwoByte);
  ASSERT_TRUE(crc.ok());
  EXPECT_EQ(crc->bytes, (Bytes{0x8B, 0x02}));
  EXPECT_EQ(crc->switches_crc_to, CrcMode::TwoByte);
  EXPECT_TRUE(enc.set_range(SensorKind::Gyro, 1)->changes_config);
  EXPECT_FALSE(enc.get_status()->changes_config);
  EXPECT_EQ(enc.reset_calibration()->bytes, (Bytes{0x5B}));
  EXPECT_EQ(enc.persist_calib_dump()->bytes, (Bytes{0x9B}));

  Bytes image(300);
  for (std::size_t i = 0; i < image.size(); ++i) image[i] = uint8_t(i);
  auto chunks = enc.write_calib_dump(image);
  ASSERT_TRUE(chunks.ok());
  ASSERT_EQ(chunks->size(), 3u);
  EXPECT_EQ((*chunks)[2].bytes.size(), 4u + 44u);
  EXPECT_EQ((Bytes{(*chunks)[2].bytes.begin(), (*chunks)[2].bytes.begin() + 4}), (Bytes{0x98, 44, 0x00, 0x01}));
  const CommandEncoder old(shimmer3(FirmwareVersion{3, 0, 6, 0}));
  EXPECT_EQ(old.get_calib_dump(0, 128).error().code, "commandNotSupported");  // code 6 < 7
}

TEST(CalibrationBlock, RoundTripsWithGyroScaledByOneHundred) {
  calibration::CalibrationParameters p;
  p.offset = Vec3(12, -7, 30000);
  p.sensitivity = Vec3(65.5, 65.51, 131);
  p.alignment << 0, -1, 0, -1, 0, 0, 0.02, 0.01, -0.99;
  auto block = encode_calibration_block(p, SensorKind::Gyro, Hardware::Shimmer3);
  ASSERT_TRUE(block.ok());
  EXPECT_EQ((*block)[6], 0x19);  // 6550 = 0x1996, big-endian
  EXPECT_EQ((*block)[7], 0x96);
  EXPECT_EQ((*block)[4], 0x75);  // 30000 = 0x7530
  EXPECT_EQ((*block)[12 + 1], 0x9C);  // -1.0 x 100 = -100
  const auto back = decode_calibration_block(*block, SensorKind::Gyro, Hardware::Shimmer3);
  ASSERT_EQ(back.state, BlockState::Valid);
  EXPECT_EQ(back.parameters.offset, p.offset);
  EXPECT_NEAR(back.parameters.sensitivity[1], 65.51, 1e-12);
  EXPECT_LT((back.parameters.alignment - p.alignment).cwiseAbs().maxCoeff(), 1e-12);
  // Shimmer2r gyro: 2.73 <-> 273 (the C# host's choice, docs/protocol.md).
  calibration::CalibrationParameters s2 = p;
  s2.offset = Vec3(1843, 1843, 1843);
  s2.sensitivity = Vec3(2.73, 2.73, 2.73);
  auto b2 = encode_calibration_block(s2, SensorKind::Gyro, Hardware::Shimmer2r);
  ASSERT_TRUE(b2.ok());
  EXPECT_EQ(((*b2)[6] << 8) | (*b2)[7], 273);
  // Accelerometer sensitivities go unscaled.
  s2.sensitivity = Vec3(83, 83, 83);
  auto b3 = encode_calibration_block(s2, SensorKind::LnAccel, Hardware::Shimmer3);
  ASSERT_TRUE(b3.ok());
  EXPECT_EQ(((*b3)[6] << 8) | (*b3)[7], 83);
}

TEST(CalibrationBlock, ValuesThatDoNotFitAreErrors) {
  calibration::CalibrationParameters p;
  p.sensitivity = Vec3(83, 83, 83);
  p.offset = Vec3(40000, 0, 0);
  EXPECT_EQ(encode_calibration_block(p, SensorKind::LnAccel, Hardware::Shimmer3).error().code, "parameterOutOfRange");
  p.offset = Vec3::Zero();
  p.sensitivity = Vec3(400, 83, 83);  // gyro x100 = 40000 > int16
  EXPECT_EQ(encode_calibration_block(p, SensorKind::Gyro, Hardware::Shimmer3).error().code, "parameterOutOfRange");
  p.sensitivity = Vec3(0.004, 83, 83);
  EXPECT_EQ(encode_calibration_block(p, SensorKind::LnAccel, Hardware::Shimmer3).error().code, "invalidParameters");
  p.sensitivity = Vec3(83, 83, 83);
  p.alignment(0, 0) = 1.3;
  EXPECT_EQ(encode_calibration_block(p, SensorKind::LnAccel, Hardware::Shimmer3).error().code, "parameterOutOfRange");
  p.alignment = Mat3::Zero();  // singular
  EXPECT_EQ(encode_calibration_block(p, SensorKind::LnAccel, Hardware::Shimmer3).error().code, "invalidParameters");
  p.alignment = Mat3::Identity();
  p.offset[1] = std::nan("");
  EXPECT_EQ(encode_calibration_block(p, SensorKind::LnAccel, Hardware::Shimmer3).error().code, "nonFinite");
}

TEST(CalibrationBlock, RoundedToDeviceFormatIsTheWireResolution) {
  calibration::CalibrationParameters p;
  p.offset = Vec3(12.4, -7.6, 2047.5);
  p.sensitivity = Vec3(65.504, 65.516, 131.2);
  p.alignment << 0.004, -0.996, 0.013, -1, 0, 0, 0.02, 0.0149, -0.99;
  auto q = rounded_to_device_format(p, SensorKind::Gyro, Hardware::Shimmer3);
  ASSERT_TRUE(q.ok());
  EXPECT_EQ(q->offset, Vec3(12, -8, 2048));
  EXPECT_NEAR(q->sensitivity[0], 65.50, 1e-12);  // gyroscope: 0.01 count per deg/s
  EXPECT_NEAR(q->sensitivity[1], 65.52, 1e-12);
  EXPECT_NEAR(q->alignment(0, 1), -1.0, 1e-12);
  EXPECT_NEAR(q->alignment(2, 1), 0.01, 1e-12);
  // Encoding and decoding gives exactly this (the baseline of the joint choice, device_representation).
  auto block = encode_calibration_block(p, SensorKind::Gyro, Hardware::Shimmer3);
  ASSERT_TRUE(block.ok());
  EXPECT_TRUE(decode_calibration_block(*block, SensorKind::Gyro, Hardware::Shimmer3).parameters == *q);
  EXPECT_FALSE(p == *q);
  // Accelerometer sensitivities: whole counts per m/s^2.
  auto a = rounded_to_device_format(p, SensorKind::LnAccel, Hardware::Shimmer3);
  ASSERT_TRUE(a.ok());
  EXPECT_EQ(a->sensitivity, Vec3(66, 66, 131));
  p.offset[0] = 40000;
  EXPECT_EQ(rounded_to_device_format(p, SensorKind::LnAccel, Hardware::Shimmer3).error().code, "parameterOutOfRange");
}

TEST(CalibrationBlock, UnsetMarkersMeanDatasheetDefaults) {
  CalibrationBlock ff;
  ff.fill(0xFF);
  EXPECT_EQ(decode_calibration_block(ff, SensorKind::Mag, Hardware::Shimmer3).state, BlockState::BlankFF);
  CalibrationBlock zero{};
  EXPECT_EQ(decode_calibration_block(zero, SensorKind::Mag, Hardware::Shimmer3).state, BlockState::BlankZero);
  CalibrationBlock minus_one{};
  minus_one[6] = 0xFF;
  minus_one[7] = 0xFF;
  minus_one[12] = 100;
  EXPECT_EQ(decode_calibration_block(minus_one, SensorKind::Mag, Hardware::Shimmer3).state,
            BlockState::SentinelMinusOne);
  CalibrationBlock singular{};
  singular[7] = 1;
  singular[9] = 1;
  singular[11] = 1;  // sensitivities 1, alignment all zero
  EXPECT_EQ(decode_calibration_block(singular, SensorKind::Mag, Hardware::Shimmer3).state, BlockState::Invalid);

  // The model says which parameters are in effect.
  DeviceModel model(shimmer3(kLas016, 4));  // LSM303DLHC
  ASSERT_TRUE(model.set_range(SensorKind::Mag, 1).ok());
  ASSERT_TRUE(model.apply_calibration_block(SensorKind::Mag, ff).ok());
  auto mag = model.calibration(SensorKind::Mag);
  ASSERT_TRUE(mag.ok());
  EXPECT_EQ(mag->source, ParameterSource::DatasheetDefault);
  EXPECT_EQ(mag->block_state, BlockState::BlankFF);
  EXPECT_EQ(mag->parameters.sensitivity, Vec3(1100, 1100, 980));  // DLHC ±1.3 Ga
  EXPECT_EQ(parameter_source_name(mag->source), "datasheetDefault");
  // Other ranges not read yet: defaults, "missing".
  auto other = model.calibration(SensorKind::Mag, 7);
  ASSERT_TRUE(other.ok());
  EXPECT_EQ(other->block_state, BlockState::Missing);
  EXPECT_EQ(model.calibration(SensorKind::Mag, 0).error().code, "invalidRange");
  EXPECT_EQ(model.set_range(SensorKind::Mag, 0).error().code, "invalidRange");
}

TEST(CalibDump, ParsesEncodesAndReadsInChunks) {
  CalibDump dump;
  dump.firmware_id = 3;
  dump.firmware_minor = 16;
  CalibrationBlock gyro{};
  gyro[6] = 0x19;
  gyro[7] = 0x96;
  gyro[8] = 0x19;
  gyro[9] = 0x96;
  gyro[10] = 0x19;
  gyro[11] = 0x96;
  gyro[13] = 0x9C;
  gyro[15] = 0x9C;
  gyro[20] = 0x9C;
  for (uint8_t range = 0; range < 4; ++range) dump.set(SensorKind::Gyro, range, gyro, 1000 + range);
  dump.set(SensorKind::WrAccel, 1, gyro, 0);  // AHTR: config value 1 = ±16 g
  dump.entries.push_back(CalibDumpEntry{36, 0, 0, Bytes(22, 0xAB)});  // BMP180: kept as is
  const Bytes image = dump.encode();
  EXPECT_EQ(image.size(), 10u + 5 * (12 + 21) + (12 + 22));
  EXPECT_EQ(std::size_t(image[0] | (image[1] << 8)) + 2, image.size());
  auto parsed = CalibDump::parse(image);
  ASSERT_TRUE(parsed.ok()) << parsed.error().message;
  ASSERT_EQ(parsed->entries.size(), 6u);
  EXPECT_EQ(parsed->find(SensorKind::Gyro, 2)->timestamp_ticks, 1002u);
  EXPECT_EQ(parsed->encode(), image);
  Bytes truncated(image.begin(), image.end() - 1);
  EXPECT_EQ(CalibDump::parse(truncated).error().code, "invalidCalibDump");

  // Read it back as the device would serve it: 128 bytes at a time.
  CalibDumpReader reader;
  int requests = 0;
  while (auto chunk = reader.next()) {
    ++requests;
    const std::size_t n = std::min<std::size_t>(chunk->length, image.size() - chunk->offset);
    Bytes payload(3 + n);
    payload[0] = uint8_t(n);
    payload[1] = uint8_t(chunk->offset & 0xFF);
    payload[2] = uint8_t(chunk->offset >> 8);
    std::copy_n(image.begin() + chunk->offset, n, payload.begin() + 3);
    ASSERT_TRUE(reader.accept(payload).ok());
  }
  EXPECT_TRUE(reader.done());
  EXPECT_EQ(requests, 2);
  EXPECT_EQ(reader.image(), image);
  // A chunk from the wrong offset is refused.
  CalibDumpReader wrong;
  EXPECT_EQ(wrong.accept(Bytes{2, 5, 0, 0, 0}).error().code, "invalidCalibDump");

  // The model takes per-range entries and names the timestamp.
  DeviceModel model(shimmer3(kLas016, 6));
  ASSERT_TRUE(model.apply_calib_dump(*parsed).ok());
  auto g = model.calibration(SensorKind::Gyro, 3);
  ASSERT_TRUE(g.ok());
  EXPECT_EQ(g->source, ParameterSource::Stored);
  EXPECT_EQ(g->calibrated_at_ticks, 1003u);
  EXPECT_EQ(g->parameters.sensitivity, Vec3(65.5, 65.5, 65.5));
  auto wr16 = model.calibration(SensorKind::WrAccel, 1);
  ASSERT_TRUE(wr16.ok());
  EXPECT_EQ(wr16->source, ParameterSource::Stored);
}

TEST(Inquiry, Shimmer3ConfigBytesRoundTrip) {
  const std::array<uint8_t, 4> bytes = {0x5B, 0x9B, 0x39, 0xC9};
  const auto c = Shimmer3Config::decode(std::span<const uint8_t, 4>(bytes));
  EXPECT_EQ(c.wr_accel_rate, 5);
  EXPECT_EQ(c.wr_accel_range, 2);
  EXPECT_TRUE(c.wr_accel_low_power);
  EXPECT_TRUE(c.wr_accel_high_resolution);
  EXPECT_EQ(c.mpu_rate_divider, 0x9B);
  EXPECT_EQ(c.mag_range, 1);
  EXPECT_EQ(c.mag_rate, 6);
  EXPECT_EQ(c.gyro_range, 1);
  EXPECT_EQ(c.mpu_accel_range, 3);
  EXPECT_EQ(c.gsr_range, 4);
  EXPECT_TRUE(c.expansion_power);
  EXPECT_EQ(c.encode(), bytes);
}

TEST(Inquiry, ChipRatesFollowTheSamplingRate) {
  const std::array<uint8_t, 4> defaults = {0x50, 0x9B, 0x39, 0x08};  // 100 Hz accel, 51.28 Hz MPU, 75 Hz mag
  const auto c = Shimmer3Config::decode(std::span<const uint8_t, 4>(defaults));
  sensors::ChipSet old_imu{Chip::KXRB5_2042, Chip::LSM303DLHC, Chip::MPU9150, Chip::LSM303DLHC};
  // 51.2 Hz: the defaults already fit (the MPU divider 155 is 8000/156 = 51.28 Hz).
  EXPECT_EQ(with_chip_rates_for(c, old_imu, 51.2), c);
  const auto fast = with_chip_rates_for(c, old_imu, 512);
  EXPECT_EQ(fast.wr_accel_rate, 9);      // 1344 Hz, the first ODR not below 512 Hz
  EXPECT_EQ(fast.mag_rate, 7);           // 220 Hz, the fastest
  EXPECT_EQ(fast.mpu_rate_divider, 14);  // 8000 / 15 = 533 Hz
  EXPECT_EQ(fast.wr_accel_range, c.wr_accel_range);
  EXPECT_EQ(fast.gyro_range, c.gyro_range);
  EXPECT_EQ(fast.mag_range, c.mag_range);
  const auto slow = with_chip_rates_for(c, old_imu, 10.24);
  EXPECT_EQ(slow.wr_accel_rate, 3);  // 25 Hz
  EXPECT_EQ(slow.mag_rate, 4);       // 15 Hz
  // New-IMU boards: the LSM303AHTR's rate codes are not known; they stay.
  sensors::ChipSet new_imu{Chip::KXTC9_2050, Chip::LSM303AHTR, Chip::MPU9250, Chip::LSM303AHTR};
  const auto ahtr = with_chip_rates_for(c, new_imu, 512);
  EXPECT_EQ(ahtr.wr_accel_rate, c.wr_accel_rate);
  EXPECT_EQ(ahtr.mag_rate, c.mag_rate);
  EXPECT_EQ(ahtr.mpu_rate_divider, 14);
}

TEST(Inquiry, Shimmer2rLayoutAndErrors) {
  const auto d = DeviceDescription::identify(Hardware::Shimmer2r, FirmwareVersion{1, 1, 2, 0}, {});
  // rate code 20 (51.2 Hz), accel range 3 (6 g), config 0, 9 channels, buffer 1
  const Bytes payload = {20, 3, 0, 9, 1, 0, 1, 2, 3, 4, 5, 6, 7, 8};
  auto q = parse_inquiry(payload, d.hardware, d.chips, d.timestamp_bytes());
  ASSERT_TRUE(q.ok()) << q.error().message;
  EXPECT_DOUBLE_EQ(q->rate_hz(), 51.2);
  EXPECT_EQ(q->period_ticks(), 640u);
  EXPECT_EQ(q->range_of(SensorKind::LnAccel), 3);
  EXPECT_EQ(q->layout.packet_size, 1 + 2 + 18);
  EXPECT_TRUE(q->layout.has(SensorKind::Mag));
  Bytes buffered = payload;
  buffered[4] = 4;
  EXPECT_EQ(parse_inquiry(buffered, d.hardware, d.chips, 2).error().code, "unsupportedBufferSize");
  Bytes short_list = payload;
  short_list.pop_back();
  EXPECT_EQ(parse_inquiry(short_list, d.hardware, d.chips, 2).error().code, "invalidInquiry");
  Bytes unknown = payload;
  unknown.back() = 0x30;
  EXPECT_EQ(parse_inquiry(unknown, d.hardware, d.chips, 2).error().code, "unknownChannel");
}

}  // namespace
}  // namespace shimmercal::protocol

namespace shimmercal::protocol {
namespace {

// The CRC's table-driven form must equal the firmware's byte-wise update for every length.
uint16_t reference_crc(const std::vector<uint8_t>& bytes) {
  auto step = [](uint16_t crc, uint8_t b) {
    crc = uint16_t((crc >> 8) | (crc << 8));
    crc ^= b;
    crc ^= uint16_t((crc & 0xFF) >> 4);
    crc ^= uint16_t(crc << 12);
    crc ^= uint16_t((crc & 0xFF) << 5);
    return crc;
  };
  uint16_t crc = 0xB0CA;
  for (uint8_t b : bytes) crc = step(crc, b);
  if (bytes.size() % 2) crc = step(crc, 0);
  return crc;
}

TEST(ShimmerCrc, TableFormEqualsTheFirmwareUpdate) {
  uint32_t x = 1;
  for (std::size_t len = 0; len < 300; ++len) {
    std::vector<uint8_t> bytes(len);
    for (auto& b : bytes) {
      x = x * 1664525u + 1013904223u;
      b = uint8_t(x >> 24);
    }
    ASSERT_EQ(shimmer_crc(bytes), reference_crc(bytes)) << len;
  }
}


TEST(Inquiry, AFixedRangeChipHasItsOnlyRangeWhateverTheConfigByte) {
  // New-IMU Shimmer3 (SR31 rev 6): the LSM303AHTR magnetometer has one range, code 0, but the
  // firmware leaves the gain bits at the LSM303DLHC default 1; the model must not report a
  // range the chip does not have (params.get then found no table entry for it).
  const auto d = DeviceDescription::identify(Hardware::Shimmer3, FirmwareVersion{3, 0, 16, 0},
                                             sensors::DaughterCard{31, 6, 0});
  ASSERT_EQ(d.chips.of(SensorKind::Mag), Chip::LSM303AHTR);
  Shimmer3Config c;
  c.mag_range = 1;
  c.gyro_range = 1;
  const auto cfg = c.encode();
  const Bytes payload = {0x80, 0x02, cfg[0], cfg[1], cfg[2], cfg[3], 3, 1, 0x07, 0x08, 0x09};  // mag X Y Z
  auto q = parse_inquiry(payload, d.hardware, d.chips, d.timestamp_bytes());
  ASSERT_TRUE(q.ok()) << q.error().message;
  EXPECT_EQ(q->range_of(SensorKind::Mag), 1);  // what the device said
  DeviceModel model(d);
  ASSERT_TRUE(model.apply_inquiry(*q).ok());
  EXPECT_EQ(model.range_of(SensorKind::Mag), 0);  // what the chip has
  EXPECT_EQ(model.range_of(SensorKind::Gyro), 1);  // ranged chips keep theirs
  EXPECT_TRUE(model.calibration(SensorKind::Mag).ok());
}

}  // namespace
}  // namespace shimmercal::protocol
