// shimmercal: the offline command line. Solves run recordings without a device, makes
// synthetic recordings from the emulator's model, reads the daemon's history and parameter
// files, and talks to a running daemon for a connected device's parameter files.
#include <cstdio>
#include <string_view>

#include "cli/commands.hpp"
#include "core/formats/recording.hpp"

namespace shimmercal::cli {

Args::Args(std::span<char* const> argv) {
  for (char* a : argv) items_.emplace_back(a);
}

std::optional<std::string> Args::take(std::string_view name) {
  const std::string flag = "--" + std::string(name);
  for (std::size_t i = 0; i < items_.size(); ++i) {
    if (items_[i] == flag) {
      if (i + 1 >= items_.size() || items_[i + 1].rfind("--", 0) == 0) {
        error_ = flag + " needs a value";
        items_.erase(items_.begin() + long(i));
        return std::nullopt;
      }
      std::string v = items_[i + 1];
      items_.erase(items_.begin() + long(i), items_.begin() + long(i) + 2);
      return v;
    }
    if (items_[i].rfind(flag + "=", 0) == 0) {
      std::string v = items_[i].substr(flag.size() + 1);
      items_.erase(items_.begin() + long(i));
      return v;
    }
  }
  return std::nullopt;
}

std::vector<std::string> Args::take_all(std::string_view name) {
  std::vector<std::string> out;
  while (auto v = take(name)) out.push_back(*v);
  return out;
}

bool Args::take_flag(std::string_view name) {
  const std::string flag = "--" + std::string(name);
  for (std::size_t i = 0; i < items_.size(); ++i)
    if (items_[i] == flag) {
      items_.erase(items_.begin() + long(i));
      return true;
    }
  return false;
}

std::string Args::take_subcommand() {
  if (items_.empty() || items_.front().rfind("--", 0) == 0) return {};
  std::string sub = items_.front();
  items_.erase(items_.begin());
  return sub;
}

std::vector<std::string> Args::rest() {
  for (const auto& a : items_)
    if (a.rfind("--", 0) == 0 && error_.empty()) error_ = "unknown option " + a;
  return items_;
}

}  // namespace shimmercal::cli

int main(int argc, char** argv) {
  using namespace shimmercal::cli;
  if (argc < 2) {
    print_help({});
    return kExitUsage;
  }
  const std::string_view command = argv[1];
  Args args(std::span<char* const>(argv + 2, std::size_t(argc - 2)));
  if (command == "--help" || command == "-h" || command == "help") {
    print_help(argc > 2 ? std::string_view(argv[2]) : std::string_view());
    return kExitOk;
  }
  if (args.take_flag("help")) {
    print_help(command);
    return kExitOk;
  }
  if (command == "--print-man-page") {
    std::fputs(man_page_roff().c_str(), stdout);
    return kExitOk;
  }
  if (command == "--version" || command == "version") {
    // The same form as shimmercald --version, with the recording format it reads and writes.
    std::printf("shimmercal %s (recordings %.*s)\n", SHIMMERCAL_VERSION, int(shimmercal::formats::kRecordingFormat.size()),
                shimmercal::formats::kRecordingFormat.data());
    return kExitOk;
  }
  if (command == "solve") return run_solve(args);
  if (command == "simulate") return run_simulate(args);
  if (command == "history") return run_history(args);
  if (command == "params") return run_params(args);
  if (command == "lab") return run_lab(args);
  std::fprintf(stderr, "shimmercal: unknown command \"%s\" (solve, simulate, history, params, lab, help, --version)\n",
               argv[1]);
  return kExitUsage;
}
