#pragma once
// The method table and the dispatcher. A method is {name, docs, parameter schema, result
// schema, the errors it may return, access rules, handler}. The dispatcher applies the
// envelope rules, the access rules and the schema, so handlers see validated, named
// parameters and only do their work. Handlers may reply later, from any thread: the
// Responder hands the reply to the transport's sink, which moves it onto the client's
// strand.
#include <functional>
#include <map>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "api/client.hpp"
#include "api/errors.hpp"
#include "api/jsonrpc.hpp"
#include "api/schema.hpp"

namespace shimmercal::api {

// What the transport receives for one incoming message.
struct Reply {
  std::string text;  // the response (or batch of responses); empty when nothing is owed
  // To run right after `text` has been queued for sending (subscriptions activate here).
  std::vector<std::function<void()>> after_queued;
};
using ReplySink = std::function<void(Reply)>;

// The completion handle of one call. Copyable; the first completion wins and later ones
// are ignored. If every copy is destroyed without a reply, the client gets internalError
// ("the server dropped the request"), so no request is ever left hanging.
class Responder {
 public:
  struct Completion {
    std::optional<RpcError> error;
    nlohmann::json result;
    std::vector<std::function<void()>> after_queued;
  };
  using Complete = std::function<void(Completion)>;

  explicit Responder(Complete complete);

  void result(nlohmann::json value) const;
  void error(const Error& e) const;  // numbered through the error table
  void error(RpcError e) const;
  // Runs `hook` once the reply is queued on the client's connection (also for
  // notifications and errors, where no reply text is sent).
  void after_reply(std::function<void()> hook) const;
  bool done() const;

 private:
  struct State;
  std::shared_ptr<State> state_;
};

using Handler = std::function<void(const nlohmann::json& params, const std::shared_ptr<ClientSession>& client,
                                   Responder respond)>;

// Where a method's blocking work runs (disk reads, fsyncs, solvers): the daemon gives such
// methods one worker thread of their own (Daemon::blocking_runner()) so that they never hold
// an I/O thread; an empty runner runs the work inline (tests, library users).
using BlockingRunner = std::function<void(std::function<void()>)>;
// Runs `work` through `run` and replies with its result (from the worker's thread).
void run_and_reply(const BlockingRunner& run, Responder respond, std::function<Result<nlohmann::json>()> work);

struct MethodSpec {
  std::string name;     // "area.verb"
  std::string summary;  // one line
  std::string description;
  Schema params = Schema::object({});  // an object schema; positional params map onto its field order
  Schema result = Schema::any();
  std::vector<std::string> errors;     // application error names the method may return
  bool requires_auth = true;           // false only for auth.login
  bool needs_notifications = false;    // WebSocket only (it pushes notifications)
  Handler handler;
};

// A notification the server sends (documented next to the methods).
struct NotificationSpec {
  std::string method;  // "event", "stream.data"
  std::string summary;
  Schema result = Schema::any();  // the schema of params.result
};

class MethodTable {
 public:
  // Registration happens at start-up; a duplicate name is a programming error (throws
  // std::logic_error), as is a parameter schema that is not an object.
  void add(MethodSpec spec);
  void add_notification(NotificationSpec spec);
  const MethodSpec* find(std::string_view name) const;
  // Sorted by name.
  std::vector<const MethodSpec*> methods() const;
  const std::vector<NotificationSpec>& notifications() const { return notifications_; }

 private:
  std::map<std::string, MethodSpec, std::less<>> methods_;
  std::vector<NotificationSpec> notifications_;
};

// Hooks for metrics and logs (all optional; called from the dispatching thread or, for
// on_error, from wherever the handler replied).
struct DispatchObserver {
  std::function<void(std::string_view method, bool known)> on_call;
  std::function<void(std::string_view method, const RpcError& error)> on_error;
  std::function<void(std::string_view method, std::string_view what)> on_internal_error;
};

class Dispatcher {
 public:
  Dispatcher(const MethodTable& table, Limits limits, DispatchObserver observer = {});

  // Handles one message (a request or a batch). `sink` is called exactly once, possibly
  // later and from another thread, when every response of the message is known.
  void handle(std::string_view text, const std::shared_ptr<ClientSession>& client, ReplySink sink) const;

  const Limits& limits() const { return limits_; }
  const MethodTable& table() const { return table_; }

 private:
  void dispatch(const Request& request, const std::shared_ptr<ClientSession>& client, Responder respond) const;

  const MethodTable& table_;
  Limits limits_;
  DispatchObserver observer_;
};

}  // namespace shimmercal::api
