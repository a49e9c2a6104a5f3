#pragma once
// CalibrationManager: the daemon's api::CalibrationService. It runs one core::procedure per
// (device, sensor) on the samples of the DeviceService's sample sink (called on each device's
// strand, so devices run in parallel), keeps the application's parameters, records runs and
// hands solved runs to the history.
//
// - A run is bound to the sensor's range at start: a stream whose layout shows another range,
//   or a reconfiguration to another range, aborts it (rangeChanged).
// - Runs survive link loss: the step in progress fails with linkLost, completed steps stay,
//   and steps can be taken again once the connection has streamed again.
// - Sample times continue across reconnections (a device clock that restarts is shifted), so
//   the procedure's device-time timeouts stay meaningful.
// - State directory: recordings/<run>.jsonl (core/formats recording, rewritten atomically
//   after every completed step, at solve and at abort) and app-parameters.json.
//
// Thread-safe. Commands may come from any thread; replies and events are delivered from the
// thread that completes them (a device strand or the executor).
#include <boost/asio/any_io_executor.hpp>

#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>

#include "api/calibration_service.hpp"
#include "api/dispatcher.hpp"
#include "api/history_methods.hpp"
#include "api/history_sink.hpp"
#include "core/procedure/procedure.hpp"

namespace shimmercal::calibrations {

using sensors::SensorKind;

struct CalibrationOptions {
  std::string state_dir;  // empty: recordings and app parameters are kept in memory only
  procedure::ProcedureOptions procedure;
  // Where recordings are written (a few hundred kilobytes and an fsync each): the daemon's
  // blocking worker, so that no I/O thread waits for the disk. Empty: the executor.
  api::BlockingRunner file_writer;
};

// Where run events go (the daemon: NotificationHub::publish_event). `event` has a "type".
using EventPublisher = std::function<void(std::string_view device, nlohmann::json event)>;

class CalibrationManager final : public api::CalibrationService {
 public:
  // `history` may be null (no history store): solved runs are then only recorded as files.
  // `previous` is where a solve looks up the previous calibration for its drift (the same
  // history, read); null: every drift is null.
  CalibrationManager(const boost::asio::any_io_executor& executor, api::DeviceService& devices,
                     CalibrationOptions options, EventPublisher publish, api::HistorySink* history = nullptr,
                     const api::HistoryService* previous = nullptr);
  ~CalibrationManager() override;
  CalibrationManager(const CalibrationManager&) = delete;
  CalibrationManager& operator=(const CalibrationManager&) = delete;

  // Reads app-parameters.json from the state directory; problems are logged and returned as
  // text (the file is then left as it is and not overwritten until the next change).
  std::string load();
  // Ends every run (waiting steps fail with shuttingDown) and detaches from the devices.
  void shutdown();

  // api::CalibrationService
  void start(const std::string& device, SensorKind sensor, const api::Caller& caller, Reply done) override;
  void begin_step(const std::string& device, SensorKind sensor, const api::StepRequest& request, api::StepWait wait,
                  const api::Caller& caller, Reply done) override;
  Result<nlohmann::json> end_step(const std::string& device, SensorKind sensor, const std::string& step,
                                  const api::Caller& caller) override;
  Result<nlohmann::json> status(const std::string& device, SensorKind sensor) const override;
  Result<nlohmann::json> solve(const std::string& device, SensorKind sensor, calibration::Method method,
                               const api::Caller& caller) override;
  Result<nlohmann::json> abort(const std::string& device, SensorKind sensor, const api::Caller& caller) override;
  std::vector<api::AppParameters> app_parameters(const std::string& device) const override;
  Result<api::AppParameters> set_app_parameters(const std::string& device, SensorKind sensor,
                                                const std::optional<api::RangeRequest>& range,
                                                const calibration::CalibrationParameters& parameters,
                                                const api::Caller& caller) override;
  Result<std::vector<api::AppParameters>> import_app_parameters(const std::string& device,
                                                                std::vector<api::AppParameters> sets,
                                                                const api::Caller& caller) override;

  struct State;

 private:
  std::shared_ptr<State> state_;
};

}  // namespace shimmercal::calibrations
