#pragma once
// The daemon process: builds the method table and the services from the configuration,
// then (run) binds, serves, and on SIGTERM drains. The constructor does no I/O, so the
// method table, and the documents generated from it, are available without serving.
#include <memory>

#include "api/dispatcher.hpp"
#include "daemon/config.hpp"

namespace shimmercal::daemon {

class Daemon {
 public:
  explicit Daemon(Config config);
  ~Daemon();
  Daemon(const Daemon&) = delete;
  Daemon& operator=(const Daemon&) = delete;

  const api::MethodTable& methods() const;
  // Serves until drained after SIGTERM/SIGINT (exit code 0) or a start-up failure (1). A
  // second signal during the drain ends the process at once (128 + signal).
  int run();

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace shimmercal::daemon
