// calibration.solve works through the BlockingRunner it was given (the daemon's worker):
// the handler returns without solving, and the reply comes when the worker has run the job.
// Without a runner it replies at once. The caller's lease token travels with the job.
#include <gtest/gtest.h>

#include <functional>
#include <vector>

#include "api/calibration_methods.hpp"
#include "api_test_support.hpp"

namespace shimmercal::api {
namespace {

using nlohmann::json;
using testing::MemoryClient;

// Only solve does anything; the other calls are not used here.
struct SolveOnly final : CalibrationService {
  int solves = 0;
  Caller last_caller;
  calibration::Method last_method = calibration::Method::Best;

  void start(const std::string&, SensorKind, const Caller&, Reply done) override { done(json::object()); }
  void begin_step(const std::string&, SensorKind, const StepRequest&, StepWait, const Caller&, Reply done) override {
    done(json::object());
  }
  Result<json> end_step(const std::string&, SensorKind, const std::string&, const Caller&) override { return json::object(); }
  Result<json> status(const std::string&, SensorKind) const override { return json::object(); }
  Result<json> solve(const std::string& device, SensorKind sensor, calibration::Method method,
                     const Caller& caller) override {
    ++solves;
    last_caller = caller;
    last_method = method;
    return json{{"device", device}, {"sensor", sensors::sensor_api_name(sensor)}};
  }
  Result<json> abort(const std::string&, SensorKind, const Caller&) override { return json::object(); }
  std::vector<AppParameters> app_parameters(const std::string&) const override { return {}; }
  Result<AppParameters> set_app_parameters(const std::string&, SensorKind, const std::optional<RangeRequest>&,
                                           const calibration::CalibrationParameters&, const Caller&) override {
    return make_error("notImplemented", "not used here");
  }
  Result<std::vector<AppParameters>> import_app_parameters(const std::string&, std::vector<AppParameters>,
                                                           const Caller&) override {
    return make_error("notImplemented", "not used here");
  }
};

const std::string kSolve =
    json{{"jsonrpc", "2.0"},
         {"id", 1},
         {"method", "calibration.solve"},
         {"params", {{"device", "dev1"}, {"sensor", "gyro"}, {"method", "shimmer"}}}}
        .dump();

TEST(CalibrationMethods, SolveRepliesFromTheWorker) {
  SolveOnly service;
  std::vector<std::function<void()>> queued;
  MethodTable table;
  register_calibration_methods(table, service, [&queued](std::function<void()> job) { queued.push_back(std::move(job)); });
  const Dispatcher dispatcher(table, Limits{});
  auto client = std::make_shared<MemoryClient>();

  std::optional<Reply> reply;
  dispatcher.handle(kSolve, client, [&reply](Reply r) { reply = std::move(r); });
  EXPECT_FALSE(reply.has_value()) << "replied on the caller's thread";
  EXPECT_EQ(service.solves, 0);
  ASSERT_EQ(queued.size(), 1u);

  queued.front()();
  ASSERT_TRUE(reply.has_value());
  const json r = json::parse(reply->text);
  ASSERT_TRUE(r.contains("result")) << r.dump();
  EXPECT_EQ(r["result"]["sensor"], "gyro");
  EXPECT_EQ(service.solves, 1);
  EXPECT_EQ(service.last_method, calibration::Method::Shimmer);
  EXPECT_EQ(service.last_caller.client_id, client->client_id());
  EXPECT_FALSE(service.last_caller.alive.expired());  // the client's lease token came along
}

TEST(CalibrationMethods, SolveWithoutARunnerRepliesAtOnce) {
  SolveOnly service;
  MethodTable table;
  register_calibration_methods(table, service);
  const Dispatcher dispatcher(table, Limits{});
  auto client = std::make_shared<MemoryClient>();
  const json r = testing::run_json(dispatcher, kSolve, client);
  ASSERT_TRUE(r.contains("result")) << r.dump();
  EXPECT_EQ(service.solves, 1);
}

}  // namespace
}  // namespace shimmercal::api
