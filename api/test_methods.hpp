#pragma once
// test.*: a self-test source for the push plumbing and for asynchronous replies, enabled
// only with `--test-source` (never in a production configuration). Events go to the
// "events" topics as device "test"; data batches to the live stream ("test", "raw").
#include <functional>

#include "api/dispatcher.hpp"

namespace shimmercal::api {

inline constexpr const char* kTestDevice = "test";

class TestService {
 public:
  virtual ~TestService() = default;
  // Publish `count` items `interval_ms` apart (0: as fast as the event loop allows), then
  // call `done` with the number published.
  virtual void emit_events(int count, int interval_ms, int payload_bytes, std::function<void(int)> done) = 0;
  virtual void emit_data(int count, int interval_ms, int samples_per_batch, std::function<void(int)> done) = 0;
  // Calls `done` after `ms` milliseconds, off the caller's thread.
  virtual void delay(int ms, std::function<void()> done) = 0;
};

void register_test_methods(MethodTable& table, TestService& test);

}  // namespace shimmercal::api
