#include "api/dispatcher.hpp"

#include <fmt/format.h>

#include <mutex>
#include <optional>
#include <stdexcept>

namespace shimmercal::api {

using nlohmann::json;

// ---- Responder ----------------------------------------------------------------------

struct Responder::State {
  std::mutex mutex;
  bool done = false;
  std::vector<std::function<void()>> hooks;
  Complete complete;

  void finish(Completion c) {
    {
      std::lock_guard lock(mutex);
      if (done) return;
      done = true;
      c.after_queued = std::move(hooks);
    }
    complete(std::move(c));
  }

  ~State() {
    if (done) return;
    Completion c;
    c.error = rpc_error("internalError", "the server dropped the request without a reply",
                        "retry; if it happens again, report it with the daemon's log");
    c.after_queued = std::move(hooks);
    complete(std::move(c));
  }
};

Responder::Responder(Complete complete) : state_(std::make_shared<State>()) {
  state_->complete = std::move(complete);
}

void Responder::result(json value) const {
  Completion c;
  c.result = std::move(value);
  state_->finish(std::move(c));
}

void Responder::error(const Error& e) const { error(to_rpc_error(e)); }

void Responder::error(RpcError e) const {
  Completion c;
  c.error = std::move(e);
  state_->finish(std::move(c));
}

void Responder::after_reply(std::function<void()> hook) const {
  std::lock_guard lock(state_->mutex);
  if (!state_->done) state_->hooks.push_back(std::move(hook));
}

bool Responder::done() const {
  std::lock_guard lock(state_->mutex);
  return state_->done;
}

void run_and_reply(const BlockingRunner& run, Responder respond, std::function<Result<nlohmann::json>()> work) {
  auto job = [respond = std::move(respond), work = std::move(work)] {
    auto r = work();
    if (r) respond.result(std::move(*r));
    else respond.error(r.error());
  };
  if (run) run(std::move(job));
  else job();
}

// ---- MethodTable --------------------------------------------------------------------

void MethodTable::add(MethodSpec spec) {
  if (spec.params.type() != Schema::Type::Object) {
    throw std::logic_error("method " + spec.name + ": the parameter schema must be an object");
  }
  if (!spec.handler) throw std::logic_error("method " + spec.name + " has no handler");
  const std::string name = spec.name;
  if (!methods_.emplace(name, std::move(spec)).second) throw std::logic_error("method " + name + " registered twice");
}

void MethodTable::add_notification(NotificationSpec spec) { notifications_.push_back(std::move(spec)); }

const MethodSpec* MethodTable::find(std::string_view name) const {
  const auto it = methods_.find(name);
  return it == methods_.end() ? nullptr : &it->second;
}

std::vector<const MethodSpec*> MethodTable::methods() const {
  std::vector<const MethodSpec*> out;
  out.reserve(methods_.size());
  for (const auto& [name, spec] : methods_) out.push_back(&spec);
  return out;
}

// ---- Dispatcher ---------------------------------------------------------------------

namespace {

// Collects the responses of one message; the last completion sends them.
class Collector {
 public:
  Collector(std::size_t n, bool batch, ReplySink sink) : responses_(n), remaining_(n), batch_(batch), sink_(std::move(sink)) {}

  void complete(std::size_t index, std::optional<json> response, std::vector<std::function<void()>> hooks) {
    std::unique_lock lock(mutex_);
    responses_[index] = std::move(response);
    for (auto& h : hooks) hooks_.push_back(std::move(h));
    if (--remaining_ != 0) return;
    lock.unlock();
    Reply reply;
    reply.after_queued = std::move(hooks_);
    if (batch_) {
      json out = json::array();
      for (auto& r : responses_) {
        if (r) out.push_back(std::move(*r));
      }
      // A batch of notifications only gets nothing back, not "[]".
      if (!out.empty()) reply.text = to_text(out);
    } else if (responses_[0]) {
      reply.text = to_text(*responses_[0]);
    }
    sink_(std::move(reply));
  }

 private:
  std::mutex mutex_;
  std::vector<std::optional<json>> responses_;
  std::size_t remaining_;
  bool batch_;
  std::vector<std::function<void()>> hooks_;
  ReplySink sink_;
};

}  // namespace

Dispatcher::Dispatcher(const MethodTable& table, Limits limits, DispatchObserver observer)
    : table_(table), limits_(limits), observer_(std::move(observer)) {}

void Dispatcher::handle(std::string_view text, const std::shared_ptr<ClientSession>& client, ReplySink sink) const {
  Envelope env = parse_envelope(text, limits_);
  if (env.failure) {
    if (observer_.on_error) {
      RpcError e;
      e.code = env.failure->at("error").at("code").get<int>();
      e.name = env.failure->at("error").at("data").at("code").get<std::string>();
      observer_.on_error("", e);
    }
    sink(Reply{to_text(*env.failure), {}});
    return;
  }
  auto collector = std::make_shared<Collector>(env.items.size(), env.batch, std::move(sink));
  for (std::size_t i = 0; i < env.items.size(); ++i) {
    if (auto* invalid = std::get_if<json>(&env.items[i])) {
      if (observer_.on_error) observer_.on_error("", rpc_error("invalidRequest", ""));
      collector->complete(i, std::move(*invalid), {});
      continue;
    }
    const Request& request = std::get<Request>(env.items[i]);
    Responder respond([collector, i, id = request.id, notification = request.notification, method = request.method,
                       observer = &observer_](Responder::Completion c) {
      if (c.error && observer->on_error) observer->on_error(method, *c.error);
      std::optional<json> response;
      if (!notification) {
        response = c.error ? make_error_response(id, *c.error) : make_result_response(id, std::move(c.result));
      }
      collector->complete(i, std::move(response), std::move(c.after_queued));
    });
    dispatch(request, client, std::move(respond));
  }
}

void Dispatcher::dispatch(const Request& request, const std::shared_ptr<ClientSession>& client, Responder respond) const {
  const MethodSpec* method = table_.find(request.method);
  if (observer_.on_call) observer_.on_call(request.method, method != nullptr);

  // Every call costs budget, unknown ones too: a flood of garbage is still a flood.
  if (auto admitted = client->admit_call(); !admitted) return respond.error(admitted.error());
  if (!method) {
    return respond.error(rpc_error("methodNotFound", fmt::format("there is no method \"{}\"", request.method),
                                   "GET /openrpc.json lists the methods"));
  }
  if (method->requires_auth && !client->authenticated()) {
    return respond.error(rpc_error("unauthorized", "this connection has not authenticated",
                                   "call auth.login {token} first, or send the token with the connection"));
  }
  if (method->needs_notifications && !client->notifications()) {
    return respond.error(rpc_error("websocketRequired",
                                   fmt::format("{} pushes notifications, which need a WebSocket connection", method->name),
                                   "connect to /ws and call it there"));
  }

  json named = json::object();
  if (request.params.is_array()) {
    const auto& fields = method->params.fields();
    if (request.params.size() > fields.size()) {
      RpcError e = rpc_error("invalidParams",
                             fmt::format("params: {} takes at most {} positional parameters, got {}", method->name,
                                         fields.size(), request.params.size()),
                             "GET /openrpc.json lists the parameters in order");
      e.field = "params";
      return respond.error(std::move(e));
    }
    for (std::size_t k = 0; k < request.params.size(); ++k) named[fields[k].name] = request.params[k];
  } else if (request.params.is_object()) {
    named = request.params;
  }
  std::string bad_path;
  auto params = method->params.validate(named, "params", &bad_path);
  if (!params) {
    RpcError e = rpc_error("invalidParams", params.error().message, "GET /openrpc.json describes the parameters");
    e.field = bad_path;
    return respond.error(std::move(e));
  }

  try {
    method->handler(*params, client, respond);
  } catch (const std::exception& ex) {
    if (observer_.on_internal_error) observer_.on_internal_error(method->name, ex.what());
    respond.error(rpc_error("internalError", fmt::format("{} failed unexpectedly", method->name),
                            "see the daemon's log; report it if it happens again"));
  }
}

}  // namespace shimmercal::api
