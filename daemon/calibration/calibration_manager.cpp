#include "daemon/calibration/calibration_manager.hpp"

#include "api/calibration_methods.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <atomic>
#include <boost/asio/post.hpp>
#include <boost/asio/steady_timer.hpp>
#include <cctype>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>

#include "core/calibration/errors.hpp"
#include "core/formats/procedure_json.hpp"
#include "core/formats/recording.hpp"
#include "core/formats/parameter_units.hpp"
#include "core/formats/solution_json.hpp"
#include "core/procedure/procedures.hpp"
#include "core/util/file_name.hpp"
#include "core/util/iso_time.hpp"
#include "daemon/devices/state_files.hpp"

namespace shimmercal::calibrations {

namespace net = boost::asio;
namespace fs = std::filesystem;
using nlohmann::json;
using api::AppParameters;
using Reply = api::CalibrationService::Reply;

namespace {

constexpr const char* kAppParametersFile = "app-parameters.json";
constexpr std::string_view kAppParametersFormat = "shimmercal-app-parameters/1";
constexpr double kTicksPerSecond = 32768.0;

std::string now_iso() { return iso8601_utc(std::chrono::system_clock::now()); }

Error run_not_found(const std::string& device, SensorKind sensor) {
  return make_error("runNotFound",
                    fmt::format("no calibration run of the {} of {}", sensors::sensor_display_name(sensor), device),
                    "start one with calibration.start");
}

const sensors::SensorChip* chip_of(const api::DeviceSnapshot& s, SensorKind sensor) {
  if (!s.description) return nullptr;
  const auto chip = s.description->chips.of(sensor);
  return chip ? sensors::find_sensor_chip(sensor, *chip) : nullptr;
}

std::string range_label(const api::DeviceSnapshot& s, SensorKind sensor, uint8_t code) {
  const auto* chip = chip_of(s, sensor);
  const auto* spec = chip ? chip->find_code(code) : nullptr;
  return spec ? chip->range_label(*spec) : fmt::format("code {}", code);
}

json app_to_json(const AppParameters& a) { return api::app_parameters_json(a); }

Result<AppParameters> app_from_json(const json& j) {
  AppParameters a;
  const auto sensor = sensors::parse_sensor_kind(j.value("sensor", ""));
  if (!sensor) return make_error("invalidAppParameters", "an entry names no known sensor");
  a.sensor = *sensor;
  if (!j.contains("range_code") || !j["range_code"].is_number_unsigned())
    return make_error("invalidAppParameters", "an entry has no range_code");
  a.range_code = j["range_code"].get<uint8_t>();
  a.full_scale = j.value("full_scale", 0.0);
  auto p = formats::parameters_from_json(j.value("parameters", json::object()));
  if (!p) return p.error();
  a.parameters = *p;
  a.origin = j.value("origin", "manual");
  a.output_unit = j.value("output_unit", "");
  a.set_at = j.value("set_at", "");
  a.run = j.value("run", "");
  if (j.contains("history_id") && j["history_id"].is_number_integer()) a.history_id = j["history_id"].get<int64_t>();
  a.method = j.value("method", "");
  a.solved_at = j.value("solved_at", "");
  if (j.contains("quality") && j["quality"].is_array()) {
    for (const auto& q : j["quality"]) {
      if (!q.is_object() || !q.contains("value") || !q["value"].is_number()) continue;
      a.quality.push_back(calibration::QualityFigure{q.value("name", ""), q["value"].get<double>(), q.value("unit", ""),
                                                     q.value("description", "")});
    }
  }
  return a;
}

}  // namespace

// ---- One run

struct Run {
  struct Waiter {
    uint64_t id = 0;
    std::string step;
    Reply reply;
    std::shared_ptr<net::steady_timer> timer;  // wall-clock bound of the call
  };

  std::mutex mutex;
  std::string id, device, device_name, client;
  SensorKind sensor = SensorKind::LnAccel;
  uint8_t range_code = 0;
  std::string range_text;  // "±2 g"
  std::string started_at;
  std::unique_ptr<procedure::Procedure> procedure;
  uint64_t sink_id = 0;

  // Stream continuity.
  std::optional<uint64_t> generation;
  double time_offset_s = 0;
  std::optional<double> last_t_s;
  double period_s = 1.0 / 51.2;

  // What the stillness detector saw last (device time), between steps too: a script can wait
  // for "moved after I asked, and still again" without knowing how far behind the stream is.
  // `judged` is false until the detector's first window is full (about a second of samples):
  // before that `still` says nothing, and a run that has seen no sample has device time 0.
  bool still = false, judged = false;
  std::optional<double> still_since_s, last_moved_s;

  std::optional<Waiter> waiter;
  std::string last_instruction;
  std::string link = "streaming";
  std::optional<Error> aborted;
  std::optional<calibration::Solution> solution;
  std::optional<int64_t> history_id;
  std::string recording_path;  // empty without a state directory
  // The last calibration.solve result of each method ("shimmer", "best"), as it was replied:
  // a client that reloads (the dashboard) shows the solutions side by side again.
  std::map<std::string, json> solve_results;

  // Recording writes happen off the device strand; the newest wins.
  std::mutex save_mutex;
  uint64_t save_seq = 0, saved_seq = 0;
};

// What a locked section decided; done once the run's lock is released.
struct Actions {
  std::vector<json> events;
  std::vector<std::pair<Reply, Result<json>>> replies;
  std::shared_ptr<const calibration::CalibrationRun> recording;
  uint64_t recording_seq = 0;
  bool remove_run = false;
};

struct CalibrationManager::State : std::enable_shared_from_this<State> {
  State(const net::any_io_executor& e, api::DeviceService& d, CalibrationOptions o, EventPublisher p,
        api::HistorySink* h, const api::HistoryService* hp)
      : executor(e), devices(d), options(std::move(o)), publish(std::move(p)), history(h), previous(hp),
        log(spdlog::default_logger()->clone("calibration")) {
    if (!options.state_dir.empty()) {
      recordings_dir = (fs::path(options.state_dir) / "recordings").string();
      app_file = (fs::path(options.state_dir) / kAppParametersFile).string();
    }
  }

  using Key = std::pair<std::string, SensorKind>;

  net::any_io_executor executor;
  api::DeviceService& devices;
  CalibrationOptions options;
  EventPublisher publish;
  api::HistorySink* history;
  const api::HistoryService* previous;  // the previous calibration of a solve (drift)
  std::shared_ptr<spdlog::logger> log;
  std::string recordings_dir, app_file;

  mutable std::mutex mutex;  // runs and app; taken before a run's lock, never after
  std::map<Key, std::shared_ptr<Run>> runs;
  std::map<std::string, std::vector<AppParameters>> app;
  bool app_file_unreadable = false;
  std::atomic<uint64_t> next_waiter{1};
  uint64_t next_run = 1;

  std::shared_ptr<Run> find(const std::string& device, SensorKind sensor) const {
    std::lock_guard lock(mutex);
    const auto it = runs.find({device, sensor});
    return it == runs.end() ? nullptr : it->second;
  }

  // Lease check: the run's device is this caller's (or nobody's: then it becomes the caller's
  // if the call succeeds). The lease this call took, 0 when it took none.
  Result<uint64_t> take(const std::string& device, const api::Caller& caller) {
    if (caller.is_internal()) return uint64_t{0};
    auto held = devices.acquire(device, caller);
    if (!held) return held.error();
    return held->taken;
  }
  // A call that took the lease and failed gives it back: only calls that succeed keep one.
  template <class T>
  Result<T> keep_lease_on_success(const std::string& device, uint64_t taken, Result<T> result) {
    if (!result && taken) devices.give_back(device, taken);
    return result;
  }
  // Runs `body` with the run of (device, sensor), holding the device for `caller`; a lease
  // this call took is given back when the call fails.
  template <class Body>
  Result<json> with_held_run(const std::string& device, SensorKind sensor, const api::Caller& caller, Body body) {
    const auto taken = take(device, caller);
    if (!taken) return taken.error();
    return keep_lease_on_success(device, *taken, [&]() -> Result<json> {
      auto run = find(device, sensor);
      if (!run) return run_not_found(device, sensor);
      return body(run);
    }());
  }
  Reply keep_lease_on_success(const std::string& device, uint64_t taken, Reply done) {
    if (!taken) return done;
    return [weak = weak_from_this(), device, taken, done = std::move(done)](Result<json> r) {
      if (!r)
        if (auto self = weak.lock()) self->devices.give_back(device, taken);
      done(std::move(r));
    };
  }

  // ---- Under the run's lock

  json run_event(const Run& run, json event) const {
    event["sensor"] = sensors::sensor_api_name(run.sensor);
    event["run"] = run.id;
    return event;
  }

  // Moves the procedure's events out and settles a waiting beginStep.
  void drain(Run& run, Actions& out) {
    for (auto& e : run.procedure->take_events()) {
      if (const auto* s = std::get_if<procedure::StepStarted>(&e)) run.last_instruction = s->instruction;
      if (const auto* c = std::get_if<procedure::StepCompleted>(&e)) {
        queue_recording(run, out);
        // "face" is recorded as the face captured; the call is matched by what it asked for.
        if (run.waiter && run.waiter->step == c->summary.requested.value_or(c->summary.step)) {
          json r = {{"step", c->summary.step},
                    {"completed", true},
                    {"summary", formats::step_summary_to_json(c->summary)}};
          if (c->summary.requested) r["requested"] = *c->summary.requested;
          out.replies.emplace_back(run.waiter->reply, std::move(r));
          run.waiter.reset();
        }
      }
      if (const auto* f = std::get_if<procedure::StepFailed>(&e)) {
        if (run.waiter && run.waiter->step == f->step) {
          out.replies.emplace_back(run.waiter->reply, f->error);
          run.waiter.reset();
        }
      }
      out.events.push_back(run_event(run, formats::event_to_json(e)));
    }
  }

  void queue_recording(Run& run, Actions& out) {
    if (run.recording_path.empty() || run.procedure->run().steps.empty()) return;
    out.recording = std::make_shared<calibration::CalibrationRun>(run.procedure->run());
    out.recording_seq = ++run.save_seq;
  }

  // Ends the run: the step in progress fails with `why`, a runAborted event goes out.
  void abort_locked(Run& run, const Error& why, Actions& out) {
    if (run.aborted) return;
    if (run.procedure->active_step()) run.procedure->fail_step(why);
    drain(run, out);
    if (run.waiter) {
      out.replies.emplace_back(run.waiter->reply, why);
      run.waiter.reset();
    }
    run.aborted = why;
    queue_recording(run, out);
    out.events.push_back(run_event(run, {{"type", "runAborted"}, {"error", formats::error_to_json(why)}}));
    out.remove_run = true;
  }

  // ---- After the run's lock

  void finish(const std::shared_ptr<Run>& run, Actions& out) {
    for (auto& e : out.events) publish(run->device, std::move(e));
    for (auto& [reply, result] : out.replies) reply(std::move(result));
    if (out.recording) {
      // Off the device strand: a recording of a long run is a few hundred kilobytes.
      auto job = [self = shared_from_this(), run, rec = out.recording, seq = out.recording_seq] {
        self->write_recording(*run, *rec, seq);
      };
      if (options.file_writer) options.file_writer(std::move(job));
      else net::post(executor, std::move(job));
    }
    if (out.remove_run) {
      {
        std::lock_guard lock(mutex);
        const auto it = runs.find({run->device, run->sensor});
        if (it != runs.end() && it->second == run) runs.erase(it);
      }
      // Not from inside a sink call (the service must not be called back synchronously).
      net::post(executor, [self = shared_from_this(), run] { self->devices.remove_sample_sink(run->device, run->sink_id); });
    }
  }

  void write_recording(Run& run, const calibration::CalibrationRun& recording, uint64_t seq) {
    std::lock_guard lock(run.save_mutex);
    if (seq < run.saved_seq) return;
    std::error_code ec;
    fs::create_directories(recordings_dir, ec);
    formats::RecordingOptions o;
    o.comment = fmt::format("run {} of {} ({}), started {} by {}", run.id, run.device, run.range_text, run.started_at,
                            run.client.empty() ? "the daemon" : run.client);
    auto written = devices::write_file_atomically(run.recording_path, formats::write_recording(recording, o),
                                                  "recordingWriteFailed");
    if (!written) {
      log->error("{} ({})", written.error().message, written.error().hint);
      return;
    }
    run.saved_seq = seq;
  }

  // ---- Samples and device events (device strand)

  void on_samples(const std::shared_ptr<Run>& run, const api::SampleBatch& batch) {
    Actions out;
    {
      std::lock_guard lock(run->mutex);
      if (run->aborted || batch.size() == 0) return;
      const auto& layout = *batch.layout;
      if (!run->generation || *run->generation != layout.generation) {
        run->generation = layout.generation;
        if (layout.rate_hz > 0) run->period_s = 1.0 / layout.rate_hz;
        for (const auto& s : layout.sensors) {
          if (s.sensor == run->sensor && s.range_code != run->range_code) {
            abort_locked(*run,
                         make_error("rangeChanged",
                                    fmt::format("the {} range of {} changed (code {} -> {}) during the run, which "
                                                "was calibrating {}; the run was aborted",
                                                sensors::sensor_display_name(run->sensor), run->device,
                                                run->range_code, s.range_code, run->range_text),
                                    "start a new run (calibration.start) at the range you want to calibrate"),
                         out);
            break;
          }
        }
        // A device clock that restarted (a reconnect) is shifted to continue after the last sample.
        const double t0 = double(batch.ticks[0]) / kTicksPerSecond + run->time_offset_s;
        if (run->last_t_s && t0 <= *run->last_t_s) run->time_offset_s += *run->last_t_s - t0 + run->period_s;
      }
      if (!run->aborted) {
        for (std::size_t i = 0; i < batch.size(); ++i) {
          calibration::ImuSample sample;
          sample.t_s = double(batch.ticks[i]) / kTicksPerSecond + run->time_offset_s;
          for (std::size_t k = 0; k < layout.sensors.size(); ++k) sample.of(layout.sensors[k].sensor) = batch.at(i, k);
          run->procedure->feed(sample);
          run->last_t_s = sample.t_s;
          track_motion(*run, sample.t_s);
        }
        drain(*run, out);
      }
    }
    finish(run, out);
  }

  static void track_motion(Run& run, double t_s) {
    const auto* detector = run.procedure->stillness();
    if (!detector) return;
    const bool still = detector->still();
    run.judged = detector->judged();
    if (detector->judged() && detector->state() == calibration::StillnessDetector::State::Moving) run.last_moved_s = t_s;
    if (still && !run.still) run.still_since_s = t_s;
    run.still = still;
  }

  void on_device_event(const std::shared_ptr<Run>& run, const api::DeviceEvent& e) {
    Actions out;
    bool check_range = false;
    {
      std::lock_guard lock(run->mutex);
      if (run->aborted) return;
      if (e.type == api::DeviceEventType::State) {
        run->link = std::string(api::device_state_name(e.state));
        const bool gone = e.state == api::DeviceState::Reconnecting || e.state == api::DeviceState::Disconnected;
        if (gone && run->procedure->active_step()) {
          const std::string step = *run->procedure->active_step();
          run->procedure->fail_step(make_error(
              "linkLost",
              fmt::format("the link to {} was lost during step {} ({})", run->device, step,
                          e.reason.empty() ? std::string(api::device_state_name(e.state)) : e.reason),
              e.state == api::DeviceState::Reconnecting
                  ? "the completed steps are kept; the device reconnects by itself, then repeat the step"
                  : "the completed steps are kept; connect the device again, start streaming and repeat the step"));
          drain(*run, out);
        }
      } else if (e.type == api::DeviceEventType::Configured) {
        check_range = true;
      } else if (e.type == api::DeviceEventType::Removed) {
        abort_locked(*run,
                     make_error("runAborted", fmt::format("{} was removed from the registry", run->device),
                                "add the device again and start a new run"),
                     out);
      }
    }
    finish(run, out);
    if (check_range) {
      net::post(executor, [self = shared_from_this(), run] { self->check_range(run); });
    }
  }

  // A reconfiguration while not streaming shows only in the device's snapshot.
  void check_range(const std::shared_ptr<Run>& run) {
    auto snap = devices.get(run->device);
    if (!snap) return;
    const auto now = snap->ranges[std::size_t(run->sensor)];
    if (!now || *now == run->range_code) return;
    Actions out;
    {
      std::lock_guard lock(run->mutex);
      abort_locked(*run,
                   make_error("rangeChanged",
                              fmt::format("the {} of {} was set to {} during the run, which was calibrating {}; "
                                          "the run was aborted",
                                          sensors::sensor_display_name(run->sensor), run->device,
                                          range_label(*snap, run->sensor, *now), run->range_text),
                              "start a new run (calibration.start) at the range you want to calibrate"),
                   out);
    }
    finish(run, out);
  }

  // ---- Documents

  static json motion_json(const Run& run) {
    json m = {{"still", run.still}, {"judged", run.judged}};
    if (run.still_since_s) m["still_since_s"] = *run.still_since_s;
    if (run.last_moved_s) m["last_moved_s"] = *run.last_moved_s;
    return m;
  }

  json status_locked(const Run& run) const {
    const auto& p = *run.procedure;
    json completed = json::array();
    for (const auto& s : p.completed_steps()) completed.push_back(formats::step_summary_to_json(s));
    json j = {{"run", run.id},
              {"device", run.device},
              {"sensor", sensors::sensor_api_name(run.sensor)},
              {"range", {{"code", run.range_code}, {"label", run.range_text}}},
              {"started_at", run.started_at},
              {"link", run.link},
              {"steps", std::vector<std::string>(p.step_names().begin(), p.step_names().end())},
              {"required_steps", std::vector<std::string>(p.required_steps().begin(), p.required_steps().end())},
              {"pending_steps", p.pending_steps()},
              {"completed_steps", std::move(completed)},
              {"device_time_s", p.device_time_s()},
              {"motion", motion_json(run)},
              {"dropped_samples", p.dropped_samples()}};
    if (const auto active = p.active_step()) {
      json a = {{"step", *active}, {"instruction", run.last_instruction}};
      if (const auto st = p.active_status()) {
        a["fraction"] = st->fraction;
        a["message"] = st->message;
        a["live"] = formats::live_values_to_json(st->live);
      }
      j["active_step"] = std::move(a);
    }
    if (run.solution) j["solution"] = formats::solution_to_json(*run.solution);
    if (!run.solve_results.empty()) j["solutions"] = run.solve_results;
    if (run.history_id) j["history_id"] = *run.history_id;
    if (!run.recording_path.empty()) j["recording"] = run.recording_path;
    if (run.aborted) j["aborted"] = formats::error_to_json(*run.aborted);
    return j;
  }

  // ---- App parameters (under `mutex`)

  void put_app_locked(const std::string& device, AppParameters a) {
    auto& list = app[device];
    std::erase_if(list, [&](const AppParameters& x) { return x.sensor == a.sensor && x.range_code == a.range_code; });
    list.push_back(std::move(a));
    save_app_locked();
  }

  void save_app_locked() {
    if (app_file.empty() || app_file_unreadable) return;
    json devices_json = json::object();
    for (const auto& [device, list] : app) {
      json entries = json::array();
      for (const auto& a : list) entries.push_back(app_to_json(a));
      devices_json[device] = std::move(entries);
    }
    const json doc = {{"format", kAppParametersFormat}, {"devices", std::move(devices_json)}};
    auto written = devices::write_file_atomically(app_file, doc.dump(2) + "\n", "appParametersWriteFailed");
    if (!written) log->error("{} ({})", written.error().message, written.error().hint);
  }
};

// The sample sink of one run.
class RunSink final : public api::SampleSink {
 public:
  RunSink(std::weak_ptr<CalibrationManager::State> state, std::weak_ptr<Run> run)
      : state_(std::move(state)), run_(std::move(run)) {}
  void on_samples(const api::SampleBatch& batch) override {
    auto state = state_.lock();
    auto run = run_.lock();
    if (state && run) state->on_samples(run, batch);
  }
  void on_device_event(const api::DeviceEvent& event) override {
    auto state = state_.lock();
    auto run = run_.lock();
    if (state && run) state->on_device_event(run, event);
  }

 private:
  std::weak_ptr<CalibrationManager::State> state_;
  std::weak_ptr<Run> run_;
};

// ---- CalibrationManager

CalibrationManager::CalibrationManager(const net::any_io_executor& executor, api::DeviceService& devices,
                                       CalibrationOptions options, EventPublisher publish, api::HistorySink* history,
                                       const api::HistoryService* previous)
    : state_(std::make_shared<State>(executor, devices, std::move(options), std::move(publish), history, previous)) {}

CalibrationManager::~CalibrationManager() { shutdown(); }

std::string CalibrationManager::load() {
  auto& s = *state_;
  if (s.app_file.empty()) return {};
  std::error_code ec;
  if (!fs::exists(s.app_file, ec)) return {};
  std::ifstream in(s.app_file);
  std::ostringstream text;
  text << in.rdbuf();
  std::string problem;
  std::map<std::string, std::vector<AppParameters>> loaded;
  const json doc = json::parse(text.str(), nullptr, false);
  if (doc.is_discarded() || !doc.is_object() || doc.value("format", "") != kAppParametersFormat ||
      !doc.contains("devices") || !doc["devices"].is_object()) {
    problem = fmt::format("{} is not an app parameters file of this version; it is left as it is", s.app_file);
  } else {
    for (const auto& [device, entries] : doc["devices"].items()) {
      if (!entries.is_array()) continue;
      for (const auto& e : entries) {
        auto a = app_from_json(e);
        if (!a) {
          problem += fmt::format("{}: an entry of {} was skipped: {}. ", s.app_file, device, a.error().message);
          continue;
        }
        loaded[device].push_back(std::move(*a));
      }
    }
  }
  std::lock_guard lock(s.mutex);
  s.app = std::move(loaded);
  s.app_file_unreadable = doc.is_discarded() || !doc.is_object() || !doc.contains("devices");
  if (!problem.empty()) s.log->warn("{}", problem);
  return problem;
}

void CalibrationManager::shutdown() {
  std::map<State::Key, std::shared_ptr<Run>> runs;
  {
    std::lock_guard lock(state_->mutex);
    runs.swap(state_->runs);
  }
  for (auto& [key, run] : runs) {
    std::optional<Reply> reply;
    {
      std::lock_guard lock(run->mutex);
      if (run->waiter) reply = std::move(run->waiter->reply);
      run->waiter.reset();
      run->aborted = make_error("shuttingDown", "the daemon is stopping");
    }
    state_->devices.remove_sample_sink(run->device, run->sink_id);
    if (reply) (*reply)(make_error("shuttingDown", "the daemon is stopping; the step did not finish"));
  }
}

void CalibrationManager::start(const std::string& device, SensorKind sensor, const api::Caller& caller, Reply done) {
  auto& s = *state_;
  const auto taken = s.take(device, caller);
  if (!taken) return done(taken.error());
  done = s.keep_lease_on_success(device, *taken, std::move(done));
  auto snap = s.devices.get(device);
  if (!snap) return done(snap.error());
  if (snap->state != api::DeviceState::Connected && snap->state != api::DeviceState::Streaming) {
    return done(make_error("notConnected",
                           fmt::format("{} is {}, not connected", device, api::device_state_name(snap->state)),
                           "connect it first (device.connect)"));
  }
  if (!snap->description) return done(make_error("notConnected", fmt::format("{} is not identified yet", device)));
  const auto& desc = *snap->description;
  const auto range = snap->ranges[std::size_t(sensor)];
  if (!desc.has(sensor) || !range) {
    return done(make_error("sensorNotAvailable",
                           fmt::format("{} ({}) has no {}", device, sensors::hardware_name(desc.hardware),
                                       sensors::sensor_display_name(sensor)),
                           "calibrate one of the sensors the device has (device.get)"));
  }
  calibration::DeviceInfo info;
  info.id = device;
  info.hardware = desc.hardware;
  info.firmware = desc.firmware_label();
  info.chips = desc.chips;
  info.range_code = snap->ranges;
  if (snap->inquiry && snap->inquiry->rate_hz() > 0) info.rate_hz = snap->inquiry->rate_hz();
  auto made = procedure::make_procedure(sensor, info, s.options.procedure);
  if (!made) return done(made.error());

  auto run = std::make_shared<Run>();
  run->device = device;
  run->device_name = snap->record.name;
  run->client = caller.peer;
  run->sensor = sensor;
  run->range_code = *range;
  run->range_text = range_label(*snap, sensor, *range);
  run->started_at = now_iso();
  run->procedure = std::move(*made);
  run->period_s = 1.0 / info.rate_hz;
  run->link = std::string(api::device_state_name(snap->state));

  std::shared_ptr<Run> replaced;
  {
    std::lock_guard lock(s.mutex);
    run->id = fmt::format("{}-{}-{}-{}", devices::compact_utc_now(), file_safe(device), sensors::sensor_api_name(sensor),
                          s.next_run++);
    if (!s.recordings_dir.empty()) run->recording_path = (fs::path(s.recordings_dir) / (run->id + ".jsonl")).string();
    auto& slot = s.runs[{device, sensor}];
    replaced = slot;
    slot = run;
  }
  if (replaced) {
    Actions out;
    {
      std::lock_guard lock(replaced->mutex);
      s.abort_locked(*replaced, make_error("runAborted", fmt::format("replaced by run {}", run->id)), out);
    }
    out.remove_run = false;  // its slot already holds the new run
    s.finish(replaced, out);
    s.devices.remove_sample_sink(replaced->device, replaced->sink_id);
  }
  auto sink_id = s.devices.add_sample_sink(device, std::make_shared<RunSink>(state_, run));
  if (!sink_id) {
    std::lock_guard lock(s.mutex);
    s.runs.erase({device, sensor});
    return done(sink_id.error());
  }
  {
    std::lock_guard lock(run->mutex);
    run->sink_id = *sink_id;
  }
  s.log->info("run {} started by {}: {} of {} at {}", run->id, caller.is_internal() ? "the daemon" : caller.peer,
              sensors::sensor_display_name(sensor), device, run->range_text);
  s.publish(device, s.run_event(*run, {{"type", "runStarted"}, {"range_code", run->range_code}}));

  auto reply_status = [state = state_, run, done] {
    std::lock_guard lock(run->mutex);
    done(state->status_locked(*run));
  };
  if (snap->state == api::DeviceState::Streaming) return reply_status();
  s.devices.start_streaming(device, caller,
                            [state = state_, run, done, reply_status](Result<api::DeviceSnapshot> r) {
                              if (r) return reply_status();
                              Actions out;
                              {
                                std::lock_guard lock(run->mutex);
                                state->abort_locked(*run, r.error(), out);
                              }
                              out.replies.clear();
                              state->finish(run, out);
                              done(r.error());
                            });
}

void CalibrationManager::begin_step(const std::string& device, SensorKind sensor, const api::StepRequest& request,
                                    api::StepWait wait, const api::Caller& caller, Reply done) {
  auto& s = *state_;
  const std::string& step = request.step;
  const auto taken = s.take(device, caller);
  if (!taken) return done(taken.error());
  done = s.keep_lease_on_success(device, *taken, std::move(done));
  auto run = s.find(device, sensor);
  if (!run) return done(run_not_found(device, sensor));
  auto snap = s.devices.get(device);
  if (!snap) return done(snap.error());
  if (snap->state == api::DeviceState::Reconnecting) {
    return done(make_error("linkLost", fmt::format("the link to {} is down; it is reconnecting", device),
                           "wait for the device to be back (deviceState streaming), then begin the step"));
  }
  if (snap->state != api::DeviceState::Streaming) {
    return done(make_error("notStreaming", fmt::format("{} is {}, not streaming", device,
                                                       api::device_state_name(snap->state)),
                           "start streaming (device.startStreaming), then begin the step"));
  }
  Actions out;
  std::optional<json> immediate;
  {
    std::lock_guard lock(run->mutex);
    if (run->aborted) return done(*run->aborted);
    if (auto begun = run->procedure->begin_step(step, procedure::StepArguments{request.faces}); !begun)
      return done(begun.error());
    s.drain(*run, out);
    const auto kind = run->procedure->kind_of(step);
    if (kind == procedure::StepKind::Static && wait.wait) {
      auto timer = std::make_shared<net::steady_timer>(s.executor);
      const uint64_t id = s.next_waiter++;
      run->waiter = Run::Waiter{id, step, done, timer};
      timer->expires_after(std::chrono::milliseconds(static_cast<int64_t>(wait.timeout_s * 1000)));
      timer->async_wait([state = state_, run, id, step, timeout_s = wait.timeout_s](const boost::system::error_code& ec) {
        if (ec) return;
        Actions late;
        {
          std::lock_guard l(run->mutex);
          if (!run->waiter || run->waiter->id != id) return;
          run->procedure->fail_step(make_error(
              calibration::codes::kStepTimeout,
              fmt::format("step {} did not end within {} s (the call's timeout_s)", step, timeout_s),
              "check that the device is streaming (device.get) and hold it still as the step asks; or call with "
              "a longer timeout_s"));
          state->drain(*run, late);
        }
        state->finish(run, late);
      });
    } else {
      immediate = json{{"step", step},
                       {"completed", false},
                       {"kind", kind == procedure::StepKind::Static ? "static" : "rotation"},
                       {"instruction", run->last_instruction}};
    }
  }
  s.finish(run, out);
  if (immediate) done(std::move(*immediate));
}

Result<json> CalibrationManager::end_step(const std::string& device, SensorKind sensor, const std::string& step,
                                          const api::Caller& caller) {
  auto& s = *state_;
  return s.with_held_run(device, sensor, caller, [&](const std::shared_ptr<Run>& run) -> Result<json> {
    Actions out;
    Result<json> result = make_error(calibration::codes::kStepOutOfOrder, fmt::format("step {} did not end", step));
    {
      std::lock_guard lock(run->mutex);
      if (run->aborted) return *run->aborted;
      if (auto ended = run->procedure->end_step(step); !ended) return ended.error();
      auto events = run->procedure->take_events();
      for (const auto& e : events) {
        if (const auto* c = std::get_if<procedure::StepCompleted>(&e); c && c->summary.step == step) {
          result = json{{"step", step}, {"completed", true}, {"summary", formats::step_summary_to_json(c->summary)}};
          s.queue_recording(*run, out);
        }
        if (const auto* f = std::get_if<procedure::StepFailed>(&e); f && f->step == step) result = f->error;
        out.events.push_back(s.run_event(*run, formats::event_to_json(e)));
      }
    }
    s.finish(run, out);
    return result;
  });
}

Result<json> CalibrationManager::status(const std::string& device, SensorKind sensor) const {
  auto run = state_->find(device, sensor);
  if (!run) {
    if (auto snap = state_->devices.get(device); !snap) return snap.error();
    return run_not_found(device, sensor);
  }
  std::lock_guard lock(run->mutex);
  return state_->status_locked(*run);
}

Result<json> CalibrationManager::solve(const std::string& device, SensorKind sensor, calibration::Method method,
                                       const api::Caller& caller) {
  auto& s = *state_;
  return s.with_held_run(device, sensor, caller, [&](const std::shared_ptr<Run>& run) -> Result<json> {
    auto snap = s.devices.get(device);
    if (!snap) return snap.error();

    // What the solvers may use besides the run: the alignment reference accelerometer's app
    // parameters at its current range, the magnetometer's calibration (gyroscope runs), and the
    // other runs of the device.
    calibration::SolveContext ctx;
    std::vector<std::shared_ptr<Run>> others;
    {
      std::lock_guard lock(s.mutex);
      const auto hw = snap->description ? snap->description->hardware : sensors::Hardware::Shimmer3;
      if (const auto ref = calibration::alignment_reference_sensor(hw); ref && *ref != sensor) {
        const auto ref_range = snap->ranges[std::size_t(*ref)];
        if (const auto it = s.app.find(device); it != s.app.end() && ref_range) {
          for (const auto& a : it->second)
            if (a.sensor == *ref && a.range_code == *ref_range && a.origin != "device") ctx.alignment_reference = a.parameters;
        }
      }
      // A gyroscope run measures its turns about the vertical with the magnetometer: through the
      // magnetometer's calibration at its current range when one is known (the app's, else the
      // one stored on the device; datasheet defaults are no calibration), else from the turn.
      if (sensor == SensorKind::Gyro) {
        if (const auto mag_range = snap->ranges[std::size_t(SensorKind::Mag)]) {
          if (const auto it = s.app.find(device); it != s.app.end())
            for (const auto& a : it->second)
              if (a.sensor == SensorKind::Mag && a.range_code == *mag_range) ctx.magnetometer = a.parameters;
          if (!ctx.magnetometer)
            for (const auto& c : snap->calibration)
              if (c.sensor == SensorKind::Mag && c.range_code == *mag_range &&
                  c.source == protocol::ParameterSource::Stored)
                ctx.magnetometer = c.parameters;
        }
      }
      for (const auto& [key, r] : s.runs)
        if (key.first == device && r != run) others.push_back(r);
    }
    std::vector<calibration::CalibrationRun> related;
    related.reserve(others.size());
    for (const auto& o : others) {
      std::lock_guard lock(o->mutex);
      if (!o->procedure->run().steps.empty()) related.push_back(o->procedure->run());
    }
    for (const auto& r : related) ctx.related_runs.push_back(&r);

    Actions out;
    calibration::Solution solution;
    calibration::CalibrationRun recorded;
    std::string run_id, recording_path;
    {
      std::lock_guard lock(run->mutex);
      if (run->aborted) return *run->aborted;
      if (const auto active = run->procedure->active_step()) {
        return make_error(calibration::codes::kStepInProgress, fmt::format("step {} is still in progress", *active),
                          "let it finish (or end it with calibration.endStep), then solve");
      }
      auto solved = run->procedure->solve(method, ctx);
      if (!solved) return solved.error();
      solution = *solved;
      run->solution = solution;
      s.drain(*run, out);
      s.queue_recording(*run, out);
      recorded = run->procedure->run();
      run_id = run->id;
      recording_path = run->recording_path;
    }
    const json solution_json = formats::solution_to_json(solution);

    // The previous calibration is looked up before this run is recorded, so it is never the run itself.
    json drift = nullptr;
    std::optional<Error> drift_problem;
    if (s.previous) {
      const std::string recording_text = formats::write_recording(recorded);
      api::PreviousCalibrationQuery q;
      q.device_id = recorded.device.id;
      q.sensor = std::string(sensors::sensor_api_name(recorded.sensor));
      if (const auto code = recorded.device.range_of(recorded.sensor)) q.range_code = int(*code);
      q.method = std::string(calibration::method_name(method));
      q.output_unit = solution.output_unit;
      q.recording = &recording_text;
      if (auto d = api::drift_against_previous(*s.previous, solution, q)) drift = std::move(*d);
      else drift_problem = d.error();
    }

    std::optional<int64_t> history_id;
    std::optional<Error> history_problem;
    if (s.history) {
      api::HistoryEntry entry{snap->record.name, caller.is_internal() ? std::string("daemon") : caller.peer,
                              std::string(calibration::method_name(method)), recorded, solution_json, now_iso()};
      if (auto id = s.history->record(entry)) history_id = *id;
      else history_problem = id.error();
    }
    {
      std::lock_guard lock(run->mutex);
      run->history_id = history_id;
    }

    AppParameters app;
    app.sensor = sensor;
    {
      std::lock_guard lock(run->mutex);
      app.range_code = run->range_code;
    }
    if (const auto* chip = chip_of(*snap, sensor))
      if (const auto* spec = chip->find_code(app.range_code)) app.full_scale = spec->full_scale;
    app.parameters = solution.parameters;
    app.origin = std::string(calibration::method_name(method));
    app.output_unit = solution.output_unit;
    app.set_at = now_iso();
    app.run = run_id;
    app.history_id = history_id;
    app.method = app.origin;
    app.solved_at = app.set_at;
    app.quality = solution.quality;
    {
      std::lock_guard lock(s.mutex);
      s.put_app_locked(device, app);
    }
    out.events.push_back(s.run_event(*run, {{"type", "appParameters"}, {"range_code", app.range_code}, {"origin", app.origin}}));
    s.finish(run, out);
    s.log->info("run {} solved ({}); app parameters of {} at code {} set", run_id, calibration::method_name(method),
                sensors::sensor_api_name(sensor), app.range_code);

    json result = {{"run", run_id},
                   {"device", device},
                   {"sensor", sensors::sensor_api_name(sensor)},
                   {"method", calibration::method_name(method)},
                   {"range_code", app.range_code},
                   {"solution", solution_json},
                   {"drift", std::move(drift)},
                   {"app", app_to_json(app)}};
    if (drift_problem) result["drift_error"] = formats::error_to_json(*drift_problem);
    if (!recording_path.empty()) result["recording"] = recording_path;
    if (history_id) result["history_id"] = *history_id;
    if (history_problem) result["history_error"] = formats::error_to_json(*history_problem);
    {
      std::lock_guard lock(run->mutex);
      run->solve_results[std::string(calibration::method_name(method))] = result;
    }
    return result;
  });
}

Result<json> CalibrationManager::abort(const std::string& device, SensorKind sensor, const api::Caller& caller) {
  auto& s = *state_;
  return s.with_held_run(device, sensor, caller, [&](const std::shared_ptr<Run>& run) -> Result<json> {
    Actions out;
    json result;
    {
      std::lock_guard lock(run->mutex);
      s.abort_locked(*run,
                     make_error("runAborted", fmt::format("run {} was aborted by {}", run->id,
                                                          caller.is_internal() ? "the daemon" : caller.peer)),
                     out);
      result = {{"run", run->id}, {"aborted", true}, {"completed_steps", run->procedure->completed_steps().size()}};
      if (!run->recording_path.empty() && !run->procedure->run().steps.empty()) result["recording"] = run->recording_path;
    }
    s.finish(run, out);
    return result;
  });
}

std::vector<AppParameters> CalibrationManager::app_parameters(const std::string& device) const {
  std::lock_guard lock(state_->mutex);
  const auto it = state_->app.find(device);
  return it == state_->app.end() ? std::vector<AppParameters>{} : it->second;
}

Result<AppParameters> CalibrationManager::set_app_parameters(const std::string& device, SensorKind sensor,
                                                             const std::optional<api::RangeRequest>& range,
                                                             const calibration::CalibrationParameters& parameters,
                                                             const api::Caller& caller) {
  auto& s = *state_;
  auto snap = s.devices.get(device);
  if (!snap) return snap.error();
  const auto taken = s.take(device, caller);
  if (!taken) return taken.error();
  return s.keep_lease_on_success(device, *taken, [&]() -> Result<AppParameters> {
    if (!snap->description) {
      return make_error("notConnected", fmt::format("the hardware of {} is not known yet", device),
                        "connect the device once (device.connect) so its chips and ranges are known");
    }
    const auto* chip = chip_of(*snap, sensor);
    if (!chip) {
      return make_error("sensorNotAvailable",
                        fmt::format("{} has no {}", device, sensors::sensor_display_name(sensor)));
    }
    const sensors::RangeSpec* spec = nullptr;
    if (range) {
      auto selected = chip->select_range(range->full_scale, range->code);
      if (!selected) return selected.error();
      spec = *selected;
    } else {
      spec = chip->find_code(snap->ranges[std::size_t(sensor)].value_or(chip->default_code));
    }
    if (!spec) return make_error("invalidRange", "the sensor's current range is not known", "name the range");
    if (auto valid = calibration::validate(parameters); !valid) {
      return make_error(calibration::codes::kInvalidParameters, valid.error().message,
                        "give finite offsets, non-zero sensitivities and an invertible alignment");
    }
    AppParameters a;
    a.sensor = sensor;
    a.range_code = spec->code;
    a.full_scale = spec->full_scale;
    a.parameters = parameters;
    a.origin = "manual";
    a.method = "manual";
    a.output_unit = std::string(sensors::unit_symbol(chip->unit));
    a.set_at = now_iso();
    {
      std::lock_guard lock(s.mutex);
      s.put_app_locked(device, a);
    }
    s.publish(device, {{"type", "appParameters"},
                       {"sensor", sensors::sensor_api_name(sensor)},
                       {"range_code", a.range_code},
                       {"origin", a.origin}});
    return a;
  }());
}

Result<std::vector<AppParameters>> CalibrationManager::import_app_parameters(const std::string& device,
                                                                             std::vector<AppParameters> sets,
                                                                             const api::Caller& caller) {
  auto& s = *state_;
  auto snap = s.devices.get(device);
  if (!snap) return snap.error();
  const auto taken = s.take(device, caller);
  if (!taken) return taken.error();
  return s.keep_lease_on_success(device, *taken, [&]() -> Result<std::vector<AppParameters>> {
    if (!snap->description) {
      return make_error("notConnected", fmt::format("the hardware of {} is not known yet", device),
                        "connect the device once (device.connect) so its chips and ranges are known");
    }
    if (sets.empty()) return make_error("invalidParameters", "no parameter sets to load", "select sensors the file has");
    // Every set is checked before any is stored: a refused import changes nothing.
    const std::string now = now_iso();
    for (auto& a : sets) {
      const auto* chip = chip_of(*snap, a.sensor);
      if (!chip) {
        return make_error("sensorNotAvailable",
                          fmt::format("{} has no {}", device, sensors::sensor_display_name(a.sensor)));
      }
      const auto* spec = chip->find_code(a.range_code);
      if (!spec) {
        return make_error("invalidRange",
                          fmt::format("the {} ({}) has no range code {}", sensors::sensor_display_name(a.sensor),
                                      sensors::chip_name(chip->chip), a.range_code),
                          fmt::format("it has {}", chip->allowed_ranges()));
      }
      if (auto valid = calibration::validate(a.parameters); !valid) {
        return make_error(calibration::codes::kInvalidParameters,
                          fmt::format("{} at {}: {}", sensors::sensor_api_name(a.sensor), chip->range_label(*spec),
                                      valid.error().message),
                          "give finite offsets, non-zero sensitivities and an invertible alignment");
      }
      a.full_scale = spec->full_scale;
      a.origin = "file";
      a.set_at = now;
      a.run.clear();
      if (a.output_unit.empty()) a.output_unit = std::string(sensors::unit_symbol(chip->unit));
    }
    {
      std::lock_guard lock(s.mutex);
      auto& list = s.app[device];
      for (const auto& a : sets) {
        std::erase_if(list, [&](const AppParameters& x) { return x.sensor == a.sensor && x.range_code == a.range_code; });
        list.push_back(a);
      }
      s.save_app_locked();  // one write for the whole file
    }
    for (const auto& a : sets) {
      s.publish(device, {{"type", "appParameters"},
                         {"sensor", sensors::sensor_api_name(a.sensor)},
                         {"range_code", a.range_code},
                         {"origin", a.origin}});
    }
    s.log->info("{} parameter sets of {} loaded from a file into the application", sets.size(), device);
    return sets;
  }());
}

}  // namespace shimmercal::calibrations
