#pragma once
// The subcommands of `shimmercal` and the small argument reader they share.
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "cli/rpc_client.hpp"
#include "core/util/error.hpp"

namespace shimmercal::cli {

// Exit codes (documented in --help).
inline constexpr int kExitOk = 0;
inline constexpr int kExitFailed = 1;  // nothing solved, or an input could not be read
inline constexpr int kExitUsage = 2;

// Arguments after the subcommand: `--name value`, `--name=value`, flags and positionals.
class Args {
 public:
  explicit Args(std::span<char* const> argv);
  // Takes the value of an option (nullopt if absent); a missing value is a usage error.
  std::optional<std::string> take(std::string_view name);
  std::vector<std::string> take_all(std::string_view name);
  bool take_flag(std::string_view name);
  // The first argument when it is no option (a subcommand: `params export ...`), taken; else empty.
  std::string take_subcommand();
  // Positionals left after taking every option; usage error when options remain unknown.
  std::vector<std::string> rest();
  const std::string& error() const { return error_; }

 private:
  std::vector<std::string> items_;
  std::string error_;
};

int run_solve(Args& args);
int run_simulate(Args& args);
int run_history(Args& args);
int run_params(Args& args);
int run_lab(Args& args);
// --help text and shimmercal(1), from one table of topics (cli/help.cpp).
void print_help(std::string_view topic);
std::string man_page_roff();

// The daemon's history file, as `history` and `params export --history` find it: --db FILE
// (`history` also takes the older spelling --file FILE), or --state-dir DIR (DIR/history.sqlite);
// neither: the state directory shimmercald takes from the environment ($STATE_DIRECTORY under
// systemd). Empty, with `usage_error` set, when none of them says where it is.
std::string history_file_from_args(Args& args, std::string& usage_error);

// The daemon a command talks to: --url, else $SHIMMERCAL_URL, else kDefaultDaemonUrl; the token from
// --token-file FILE or $SHIMMERCAL_TOKEN.
Result<DaemonEndpoint> endpoint_from(const std::optional<std::string>& url, const std::optional<std::string>& token_file);

}  // namespace shimmercal::cli
