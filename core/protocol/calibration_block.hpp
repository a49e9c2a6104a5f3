#pragma once
// The 21-byte kinematic calibration block (protocol.md §11.1), used by the single-sensor
// GET/SET commands, the all-calibration response and the calibration dump:
//   bytes 0-5   offset b_x, b_y, b_z       int16 big-endian, raw counts
//   bytes 6-11  sensitivity k_x, k_y, k_z  int16 big-endian, counts per unit x wire scale
//   bytes 12-20 alignment R (row-major)    int8, value x 100
// The wire scale of the sensitivity is 100 for gyroscopes (Shimmer3 MPU9x50: 65.5 <-> 6550;
// Shimmer2r: 2.73 <-> 273 as the C# host does) and 1 for accelerometers and magnetometers.
#include <array>
#include <cstdint>
#include <span>
#include <string_view>

#include "core/calibration/parameters.hpp"
#include "core/sensors/sensors.hpp"
#include "core/util/error.hpp"

namespace shimmercal::protocol {

using calibration::CalibrationParameters;

inline constexpr std::size_t kCalibrationBlockSize = 21;
using CalibrationBlock = std::array<uint8_t, kCalibrationBlockSize>;

// Where the parameters in effect come from.
enum class ParameterSource : uint8_t { Stored, DatasheetDefault };
std::string_view parameter_source_name(ParameterSource s);  // "stored", "datasheetDefault"

// What a block read from the device holds. Everything but Valid means "use the datasheet
// defaults": all 0xFF is blank memory (and BtStream's reset), all 0x00 is an unset block
// (Java ignores both), a first sensitivity of -1 is the C# host's marker, Invalid is a block
// that cannot calibrate (zero sensitivity or singular alignment), Missing was never read.
enum class BlockState : uint8_t { Valid, BlankFF, BlankZero, SentinelMinusOne, Invalid, Missing };
std::string_view block_state_name(BlockState s);  // "valid", "blankFF", ...

double sensitivity_wire_scale(sensors::SensorKind sensor, sensors::Hardware hw);

struct DecodedBlock {
  BlockState state = BlockState::Missing;
  CalibrationParameters parameters;  // meaningful only when state == Valid
};
// `block` must hold exactly 21 bytes (the caller frames it); anything else is Invalid.
DecodedBlock decode_calibration_block(std::span<const uint8_t> block, sensors::SensorKind sensor,
                                      sensors::Hardware hw);

// Errors (code "parameterOutOfRange" / "invalidParameters" / "nonFinite") name the value that
// does not fit: offsets and scaled sensitivities must round into int16, sensitivities must not
// round to 0, alignment entries x100 must round into int8 (|R_ij| <= 1.27).
Result<CalibrationBlock> encode_calibration_block(const CalibrationParameters& p, sensors::SensorKind sensor,
                                                  sensors::Hardware hw);

// Each number rounded alone to the block's resolution: encoded and decoded again (offsets and
// sensitivities to whole counts, gyroscope sensitivities to 0.01, alignment to 0.01). Writes do
// not store this: they store the joint choice of device_representation.hpp
// (as_stored_on_device), of which this is the baseline. Errors as encode_calibration_block.
Result<CalibrationParameters> rounded_to_device_format(const CalibrationParameters& p, sensors::SensorKind sensor,
                                                  sensors::Hardware hw);

}  // namespace shimmercal::protocol
