#include "api/server_methods.hpp"

#include "api/openrpc.hpp"

namespace shimmercal::api {

void register_server_methods(MethodTable& table, const ServerService& server) {
  table.add(MethodSpec{
      .name = "server.info",
      .summary = "Version, uptime, listening addresses, connected clients and the limits a client must respect.",
      .description = {},
      .params = Schema::object({}),
      .result = Schema::object({
          required_field("name", Schema::string().describe("always \"shimmercald\"")),
          required_field("version", Schema::string().describe("daemon version")),
          required_field("api_version", Schema::string().describe("version of this API contract")),
          required_field("started_at", Schema::string().describe("start time, ISO 8601 UTC")),
          required_field("uptime_s", Schema::number().describe("seconds since start")),
          required_field("listening", Schema::array(Schema::string()).describe("TCP addresses the daemon listens on")),
          required_field("unix_sockets",
                         Schema::array(Schema::string())
                             .describe("paths of the Unix sockets it serves (their clients need no token; `shimmercal "
                                       "--url unix:PATH`)")),
          required_field("clients", Schema::object({
                                        required_field("websocket", Schema::integer()),
                                        required_field("http", Schema::integer()),
                                    }).describe("open connections by transport")),
          required_field("subscriptions", Schema::integer().describe("active subscriptions over all clients")),
          required_field("auth", Schema::object({
                                     required_field("token_required",
                                                    Schema::boolean().describe("TCP clients need the token (Unix-socket "
                                                                               "clients never do)")),
                                 })),
          required_field("limits",
                         Schema::object({
                             required_field("max_message_bytes", Schema::integer()),
                             required_field("max_json_depth", Schema::integer()),
                             required_field("max_batch", Schema::integer()),
                             required_field("max_connections", Schema::integer()),
                             required_field("max_connections_per_client", Schema::integer()),
                             required_field("rate_limit_per_s", Schema::number()),
                             required_field("rate_limit_burst", Schema::number()),
                             required_field("send_queue_messages", Schema::integer()),
                             required_field("max_subscriptions", Schema::integer()),
                         })),
          required_field("test_source", Schema::boolean().describe("the test.* methods are enabled")),
      }),
      .errors = {},
      .requires_auth = true,
      .needs_notifications = false,
      .handler =
          [&server](const nlohmann::json&, const std::shared_ptr<ClientSession>&, Responder respond) {
            const ServerStatus s = server.status();
            respond.result({
                {"name", "shimmercald"},
                {"version", s.version},
                {"api_version", kApiVersion},
                {"started_at", s.started_at},
                {"uptime_s", s.uptime_s},
                {"listening", s.listening},
                {"unix_sockets", s.unix_sockets},
                {"clients", {{"websocket", s.websocket_clients}, {"http", s.http_clients}}},
                {"subscriptions", s.subscriptions},
                {"auth", {{"token_required", s.token_required}}},
                {"limits",
                 {{"max_message_bytes", s.rpc.max_message_bytes},
                  {"max_json_depth", s.rpc.max_depth},
                  {"max_batch", s.rpc.max_batch},
                  {"max_connections", s.max_connections},
                  {"max_connections_per_client", s.max_connections_per_client},
                  {"rate_limit_per_s", s.rate_limit_per_s},
                  {"rate_limit_burst", s.rate_limit_burst},
                  {"send_queue_messages", s.send_queue_messages},
                  {"max_subscriptions", s.max_subscriptions}}},
                {"test_source", s.test_source},
            });
          },
  });

  table.add(MethodSpec{
      .name = "auth.login",
      .summary = "Authenticates this connection with the daemon's token.",
      .description =
          "On a WebSocket opened without a token it must be the first message; any other first message, or a "
          "wrong token, is answered with `unauthorized` and the connection is closed (1008). Browsers can "
          "instead offer the subprotocols `shimmercal.v1` and `bearer.TOKEN` when opening the socket. Over "
          "HTTP send `Authorization: Bearer TOKEN` with every request instead. Without a configured token "
          "every connection is already authenticated and this succeeds; so is every connection over the "
          "daemon's Unix socket, which needs no login (a wrong token is still refused).",
      .params = Schema::object({required_field("token", Schema::string().max_length(1024))}),
      .result = Schema::object({required_field("authenticated", Schema::boolean().describe("always true"))}),
      .errors = {"unauthorized"},
      .requires_auth = false,
      .needs_notifications = false,
      .handler =
          [&server](const nlohmann::json& params, const std::shared_ptr<ClientSession>& client, Responder respond) {
            if (server.token_required() && !server.token_matches(params["token"].get<std::string>())) {
              return respond.error(rpc_error("unauthorized", "the token is wrong",
                                             "use the token from the daemon's token file"));
            }
            client->set_authenticated();
            respond.result({{"authenticated", true}});
          },
  });
}

}  // namespace shimmercal::api
