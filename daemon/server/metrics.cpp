#include "daemon/server/metrics.hpp"

#include <fmt/format.h>

#include <cmath>
#include <stdexcept>

namespace shimmercal::server {
namespace {

bool valid_name(const std::string& name) {
  if (name.empty()) return false;
  for (std::size_t i = 0; i < name.size(); ++i) {
    const char c = name[i];
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_' || c == ':' ||
                    (i > 0 && c >= '0' && c <= '9');
    if (!ok) return false;
  }
  return true;
}

// Label values escape backslash, double quote and newline.
std::string escape_label(const std::string& v) {
  std::string out;
  for (char c : v) {
    if (c == '\\') out += "\\\\";
    else if (c == '"') out += "\\\"";
    else if (c == '\n') out += "\\n";
    else out += c;
  }
  return out;
}

std::string label_text(const Labels& labels) {
  if (labels.empty()) return "";
  std::string out = "{";
  for (std::size_t i = 0; i < labels.size(); ++i) {
    if (!valid_name(labels[i].first)) throw std::logic_error("bad metric label name " + labels[i].first);
    out += fmt::format("{}{}=\"{}\"", i ? "," : "", labels[i].first, escape_label(labels[i].second));
  }
  return out + "}";
}

std::string value_text(double v) {
  if (std::isnan(v)) return "NaN";
  if (std::isinf(v)) return v > 0 ? "+Inf" : "-Inf";
  return fmt::format("{}", v);
}

}  // namespace

MetricsRegistry::Family& MetricsRegistry::family(const std::string& name, Type type, const std::string& help) {
  if (!valid_name(name)) throw std::logic_error("bad metric name " + name);
  auto [it, inserted] = families_.try_emplace(name, Family{type, help, {}});
  if (!inserted && (it->second.type != type || it->second.help != help)) {
    throw std::logic_error("metric " + name + " registered twice with a different type or help");
  }
  return it->second;
}

Counter& MetricsRegistry::counter(const std::string& name, const std::string& help, const Labels& labels) {
  std::lock_guard lock(mutex_);
  Series& s = family(name, Type::Counter, help).series[label_text(labels)];
  if (!s.counter) s.counter = std::make_unique<Counter>();
  return *s.counter;
}

Gauge& MetricsRegistry::gauge(const std::string& name, const std::string& help, const Labels& labels) {
  std::lock_guard lock(mutex_);
  Series& s = family(name, Type::Gauge, help).series[label_text(labels)];
  if (s.read) throw std::logic_error("metric " + name + " is a callback gauge");
  if (!s.gauge) s.gauge = std::make_unique<Gauge>();
  return *s.gauge;
}

void MetricsRegistry::gauge_callback(const std::string& name, const std::string& help, std::function<double()> read,
                                     const Labels& labels) {
  std::lock_guard lock(mutex_);
  Series& s = family(name, Type::Gauge, help).series[label_text(labels)];
  if (s.gauge) throw std::logic_error("metric " + name + " is a plain gauge");
  s.read = std::move(read);
}

std::string MetricsRegistry::render() const {
  std::lock_guard lock(mutex_);
  std::string out;
  for (const auto& [name, f] : families_) {
    out += fmt::format("# HELP {} {}\n# TYPE {} {}\n", name, f.help, name, f.type == Type::Counter ? "counter" : "gauge");
    for (const auto& [labels, s] : f.series) {
      if (s.counter) out += fmt::format("{}{} {}\n", name, labels, s.counter->value());
      else if (s.gauge) out += fmt::format("{}{} {}\n", name, labels, value_text(s.gauge->value()));
      else if (s.read) out += fmt::format("{}{} {}\n", name, labels, value_text(s.read()));
    }
  }
  return out;
}

}  // namespace shimmercal::server
