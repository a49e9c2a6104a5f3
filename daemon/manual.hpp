#pragma once
// shimmercald(8): the manual page, built from the same key table as --help and
// docs/configuration.md (daemon/config.cpp), printed by `shimmercald --print-man-page`.
#include <string>

namespace shimmercal::daemon {

std::string man_page_roff(const std::string& version);

}  // namespace shimmercal::daemon
