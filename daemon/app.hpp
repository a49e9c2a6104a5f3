#pragma once
// The daemon process: builds the method table and the services from the configuration,
// then (run) binds, serves, and on SIGTERM drains. The constructor does no I/O, so the
// method table, and the documents generated from it, are available without serving.
#include <memory>

#include "api/dispatcher.hpp"
#include "api/history_methods.hpp"
#include "api/history_sink.hpp"
#include "daemon/config.hpp"

namespace shimmercal::daemon {

class Daemon {
 public:
  explicit Daemon(Config config);
  ~Daemon();
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

  const api::MethodTable& methods() const;
  // Where the calibration service records every solved run (the SQLite history in the state
  // directory once run() has opened it; historyUnavailable before). Thread-safe; a record()
  // blocks the caller for one durable transaction (tens of ms, mostly fsync,
  // docs/performance.md), so call it through blocking_runner(), not on an I/O thread.
  api::HistorySink& history_sink();
  // Runs a job on the daemon's one blocking worker thread (history, solves, recordings;
  // inline before run() started it).
  api::BlockingRunner blocking_runner();
  // Serves until drained after SIGTERM/SIGINT (exit code 0) or a start-up failure (1). A
  // second signal during the drain ends the process at once (128 + signal).
  int run();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace shimmercal::daemon
