#include "api/errors.hpp"

#include <algorithm>
#include <array>

namespace shimmercal::api {
namespace {

// Ranges by area, so a number alone says where to look:
//   -32000..-32009 server and transport      -32010..-32029 devices, links, protocol
//   -32030..-32049 calibration procedures    -32050..-32069 solvers
//   -32066..-32069 parameter files           (the top of the solvers' range, which they never used)
//   -32070..-32073 parameters                -32074..-32079 history
//   -32080..-32099 devices (continued: responses, registry, links)
constexpr std::array kCodes = {
    ErrorCodeInfo{"parseError", rpc_code::kParseError, "the message is not valid JSON"},
    ErrorCodeInfo{"invalidRequest", rpc_code::kInvalidRequest,
                  "the message is not a valid JSON-RPC 2.0 request or exceeds a limit"},
    ErrorCodeInfo{"messageTooLarge", rpc_code::kInvalidRequest, "the message exceeds the size limit"},
    ErrorCodeInfo{"nestingTooDeep", rpc_code::kInvalidRequest, "the message nests deeper than the depth limit"},
    ErrorCodeInfo{"batchTooLarge", rpc_code::kInvalidRequest, "the batch has more requests than the batch limit"},
    ErrorCodeInfo{"methodNotFound", rpc_code::kMethodNotFound, "no method of that name"},
    ErrorCodeInfo{"invalidParams", rpc_code::kInvalidParams,
                  "a parameter is missing, unknown or of the wrong type; data.field names it"},
    ErrorCodeInfo{"internalError", rpc_code::kInternalError, "a bug in the server; see its log"},

    ErrorCodeInfo{"applicationError", rpc_code::kApplicationError,
                  "an application error without a number of its own; data.code names it"},
    ErrorCodeInfo{"unauthorized", -32001, "no token, or a wrong one"},
    ErrorCodeInfo{"rateLimited", -32002, "too many requests from this client"},
    ErrorCodeInfo{"shuttingDown", -32003, "the daemon is stopping and takes no new requests"},
    ErrorCodeInfo{"websocketRequired", -32004, "the method pushes notifications; call it over /ws"},
    ErrorCodeInfo{"subscriptionNotFound", -32005, "no subscription with that id on this connection"},
    ErrorCodeInfo{"tooManySubscriptions", -32006, "the connection holds the maximum of subscriptions"},
    ErrorCodeInfo{"streamNotAvailable", -32007, "the device has no live stream of that kind"},

    ErrorCodeInfo{"deviceNotFound", -32010, "no device with that id"},
    ErrorCodeInfo{"deviceBusy", -32011, "another client holds the device"},
    ErrorCodeInfo{"notConnected", -32012, "the device is not connected"},
    ErrorCodeInfo{"notStreaming", -32013, "the device is not streaming"},
    ErrorCodeInfo{"deviceTimeout", -32014, "the device did not answer in time"},
    ErrorCodeInfo{"linkFailed", -32015, "the serial, Bluetooth or TCP link failed"},
    ErrorCodeInfo{"invalidUri", -32016, "the device URI cannot be parsed"},
    ErrorCodeInfo{"unsupportedHardware", -32017, "the hardware or firmware is not supported"},
    ErrorCodeInfo{"sensorNotAvailable", -32018, "the device has no such sensor"},
    ErrorCodeInfo{"unsupportedRate", -32019, "the sampling rate is not available"},
    ErrorCodeInfo{"invalidInquiry", -32020, "the device's inquiry response is malformed"},
    ErrorCodeInfo{"invalidCalibDump", -32021, "the device's calibration memory is malformed"},
    ErrorCodeInfo{"unknownChannel", -32022, "the device reported a channel we do not know"},
    ErrorCodeInfo{"unsupportedBufferSize", -32023, "the device's buffer size is not supported"},
    ErrorCodeInfo{"sensorMissing", -32024, "the model of the device lacks that sensor"},
    ErrorCodeInfo{"invalidRange", -32025, "the sensor has no such range"},
    ErrorCodeInfo{"deviceRefused", -32026, "the device answered a command with a NACK"},
    ErrorCodeInfo{"commandNotSupported", -32027, "the firmware does not have that command"},
    ErrorCodeInfo{"fixedRange", -32028, "the sensor has a single range that cannot be changed"},
    ErrorCodeInfo{"rangeUnknown", -32029, "the sensor's current range is not known yet"},

    ErrorCodeInfo{"stepOutOfOrder", -32030, "the step cannot run in the current state"},
    ErrorCodeInfo{"deviceMoved", -32031, "the device moved during a static step"},
    ErrorCodeInfo{"wrongFace", -32032, "a different face is up than the step asks for"},
    ErrorCodeInfo{"insufficientData", -32033, "not enough data to solve"},
    ErrorCodeInfo{"stepInProgress", -32034, "another step of the run is in progress"},
    ErrorCodeInfo{"unknownStep", -32035, "the sensor's procedure has no such step"},
    ErrorCodeInfo{"sensorNotStreaming", -32036, "the stream lacks a sensor the step needs"},
    ErrorCodeInfo{"stepTimeout", -32037, "the step did not end in time"},
    ErrorCodeInfo{"poorCoverage", -32038, "the magnetometer rotation did not cover enough of the sphere"},
    ErrorCodeInfo{"tooFewPoses", -32039, "the multi-pose step held too few static poses"},
    ErrorCodeInfo{"insufficientRotation", -32040, "the turn was shorter than a full circle"},
    ErrorCodeInfo{"excessiveRotation", -32041, "the turn was longer than a full circle"},
    ErrorCodeInfo{"linkLost", -32042, "the link dropped during the step; the run continues after reconnection"},
    ErrorCodeInfo{"rangeChanged", -32043, "the sensor's range changed during the run, which was aborted"},
    ErrorCodeInfo{"runNotFound", -32044, "no calibration run of that sensor on that device"},
    ErrorCodeInfo{"runAborted", -32045, "the run was aborted"},
    ErrorCodeInfo{"magOverflow", -32046, "magnetometer readings overflowed; use a larger range"},

    ErrorCodeInfo{"degenerateData", -32050, "the data cannot determine the parameters"},
    ErrorCodeInfo{"singularMatrix", -32051, "a matrix that must be inverted is singular"},
    ErrorCodeInfo{"nonFinite", -32052, "a non-finite number (NaN or infinity) was refused"},
    ErrorCodeInfo{"missingFace", -32053, "an accelerometer face the solver needs was not captured"},
    ErrorCodeInfo{"duplicateFace", -32054, "two captures claim the same face"},
    ErrorCodeInfo{"wrongFaceAxis", -32055, "a face capture points along another axis"},
    ErrorCodeInfo{"missingTurn", -32056, "a gyroscope turn the solver needs was not captured"},
    ErrorCodeInfo{"wrongTurnAxis", -32057, "a turn was made about another axis"},
    ErrorCodeInfo{"missingStep", -32058, "a step the solver needs was not captured"},
    ErrorCodeInfo{"saturated", -32059, "samples at the sensor's limits; use a larger range"},
    ErrorCodeInfo{"invalidTimestamps", -32060, "sample times are not increasing"},
    ErrorCodeInfo{"methodUnavailable", -32061, "the method cannot solve this sensor or run"},
    ErrorCodeInfo{"unsupportedSensor", -32062, "no procedure for that sensor on this hardware"},

    ErrorCodeInfo{"invalidParameterFile", -32066,
                  "the parameter file is malformed or implausible (data.line and data.key say where); nothing was "
                  "loaded: correct the line named"},
    ErrorCodeInfo{"hardwareMismatch", -32067,
                  "the parameter file is for other hardware or chips (data.file, data.device); nothing was loaded: "
                  "pass override_hardware to load it anyway"},
    ErrorCodeInfo{"parameterFolderUnavailable", -32068,
                  "the daemon has no state directory, or its parameters/ folder cannot be read or written: start "
                  "it with --state-dir, or send the text instead of a path"},

    ErrorCodeInfo{"invalidParameters", -32070, "the calibration parameters are unusable"},
    ErrorCodeInfo{"parameterOutOfRange", -32071, "a parameter does not fit the device's format"},
    ErrorCodeInfo{"writeVerifyFailed", -32072, "the device read back different parameters"},
    ErrorCodeInfo{"parameterSourceUnavailable", -32073, "no parameters of that source exist for the device"},

    // Devices (continued): responses, the registry, and the link failures of daemon/links.
    ErrorCodeInfo{"invalidResponse", -32080, "the device sent a response that does not fit the command"},
    ErrorCodeInfo{"invalidArgument", -32081, "a command argument is outside what the device accepts"},
    ErrorCodeInfo{"registryWriteFailed", -32082, "the device registry could not be saved"},
    ErrorCodeInfo{"invalidRegistry", -32083, "the device registry file is unreadable (it was kept aside)"},
    ErrorCodeInfo{"cancelled", -32084, "the operation was cancelled (disconnect or removal)"},
    ErrorCodeInfo{"permissionDenied", -32085, "no permission to open the port"},
    ErrorCodeInfo{"noSuchDevice", -32086, "the port or device path does not exist"},
    ErrorCodeInfo{"notASerialPort", -32087, "the path is not a serial port"},
    ErrorCodeInfo{"linkBusy", -32088, "another program has the port open"},
    ErrorCodeInfo{"hostDown", -32089, "the Bluetooth device or host is down"},
    ErrorCodeInfo{"hostUnreachable", -32090, "the Bluetooth device or host cannot be reached"},
    ErrorCodeInfo{"hostNotFound", -32091, "the host name does not resolve"},
    ErrorCodeInfo{"connectionRefused", -32092, "the device or bridge refused the connection"},
    ErrorCodeInfo{"linkTimeout", -32093, "the link did not open in time"},
    ErrorCodeInfo{"bluetoothUnavailable", -32094, "the host has no usable Bluetooth"},
    ErrorCodeInfo{"linkClosed", -32095, "the link was closed by the other end"},
    ErrorCodeInfo{"ioError", -32096, "reading or writing the link failed"},

    ErrorCodeInfo{"historyNotFound", -32074, "no history entry with that id"},
    ErrorCodeInfo{"historyUnavailable", -32075, "the history database cannot be read or written"},
    ErrorCodeInfo{"historyCorrupt", -32076, "a stored history entry cannot be read back"},
    ErrorCodeInfo{"historyTooNew", -32077, "the history file was written by a newer shimmercald"},
    ErrorCodeInfo{"invalidHistoryEntry", -32078, "a run handed to the history is incomplete"},
};

}  // namespace

std::span<const ErrorCodeInfo> error_codes() { return kCodes; }

int error_code_for(std::string_view name) {
  const auto it = std::find_if(kCodes.begin(), kCodes.end(),
                               [&](const ErrorCodeInfo& e) { return e.name == name; });
  return it == kCodes.end() ? rpc_code::kApplicationError : it->code;
}

nlohmann::json RpcError::to_json() const {
  nlohmann::json data = details.is_object() ? details : nlohmann::json::object();
  data["code"] = name;
  if (!hint.empty()) data["hint"] = hint;
  if (!field.empty()) data["field"] = field;
  return {{"code", code}, {"message", message}, {"data", std::move(data)}};
}

RpcError to_rpc_error(const Error& e) {
  RpcError r;
  r.name = e.code.empty() ? std::string("applicationError") : e.code;
  r.code = error_code_for(r.name);
  // A service error must not pose as an envelope error: those numbers say the message
  // itself was wrong. (invalidParams and internalError are fair for a service to return.)
  if (r.code == rpc_code::kParseError || r.code == rpc_code::kInvalidRequest ||
      r.code == rpc_code::kMethodNotFound) {
    r.code = rpc_code::kApplicationError;
  }
  r.message = e.message;
  r.hint = e.hint;
  return r;
}

RpcError rpc_error(std::string_view name, std::string message, std::string hint) {
  RpcError r;
  r.name = std::string(name);
  r.code = error_code_for(name);
  r.message = std::move(message);
  r.hint = std::move(hint);
  return r;
}

}  // namespace shimmercal::api
