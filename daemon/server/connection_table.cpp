#include "daemon/server/connection_table.hpp"

namespace shimmercal::server {

ConnectionTable::Admission ConnectionTable::admit(uint64_t id, const std::string& client, Clock::time_point now) {
  Admission a;
  const bool per_client_reached = !client.empty() && count(client) >= limits_.max_per_client;
  const bool total_reached = static_cast<int>(entries_.size()) >= limits_.max_total;
  if (per_client_reached || total_reached) {
    // One of the client's own idle connections frees both limits at once; the total alone
    // may take anyone's.
    a.limit = per_client_reached ? Limit::PerClient : Limit::Total;
    const auto victim = longest_idle(per_client_reached ? &client : nullptr);
    if (victim == entries_.end()) return a;
    a.evicted = victim->second.session.lock();
    a.evicted_client = victim->second.client;
    a.evicted_idle = now - victim->second.idle_since;
    erase(victim);
  }
  insert(id, Entry{client, {}, true, true, now});
  a.admitted = true;
  return a;
}

void ConnectionTable::attach(uint64_t id, std::weak_ptr<SessionControl> session) {
  if (const auto it = entries_.find(id); it != entries_.end()) it->second.session = std::move(session);
}

void ConnectionTable::add_busy(uint64_t id, const std::string& client, std::weak_ptr<SessionControl> session) {
  insert(id, Entry{client, std::move(session), false, false, {}});
}

bool ConnectionTable::set_idle(uint64_t id, Clock::time_point now) {
  const auto it = entries_.find(id);
  if (it == entries_.end()) return false;
  // Idle since the last request ended, or since accept for one that has sent nothing yet.
  if (!it->second.idle) {
    it->second.idle = true;
    it->second.idle_since = now;
  }
  return true;
}

bool ConnectionTable::set_busy(uint64_t id) {
  const auto it = entries_.find(id);
  if (it == entries_.end()) return false;
  it->second.idle = false;
  return true;
}

void ConnectionTable::remove(uint64_t id) {
  if (const auto it = entries_.find(id); it != entries_.end()) erase(it);
}

int ConnectionTable::count(const std::string& client) const {
  const auto it = per_client_.find(client);
  return it == per_client_.end() ? 0 : it->second;
}

std::vector<std::shared_ptr<SessionControl>> ConnectionTable::sessions() const {
  std::vector<std::shared_ptr<SessionControl>> out;
  for (const auto& [id, e] : entries_) {
    if (auto s = e.session.lock()) out.push_back(std::move(s));
  }
  return out;
}

std::map<uint64_t, ConnectionTable::Entry>::iterator ConnectionTable::longest_idle(const std::string* client) {
  auto best = entries_.end();
  for (auto it = entries_.begin(); it != entries_.end(); ++it) {
    const Entry& e = it->second;
    if (!e.evictable || !e.idle || (client && e.client != *client)) continue;
    // A connection whose session is not attached yet (admitted on another thread a moment
    // ago) or already gone cannot be closed from here.
    if (e.session.expired()) continue;
    if (best == entries_.end() || e.idle_since < best->second.idle_since) best = it;
  }
  return best;
}

void ConnectionTable::insert(uint64_t id, Entry e) {
  if (!e.client.empty()) ++per_client_[e.client];
  entries_[id] = std::move(e);
}

void ConnectionTable::erase(std::map<uint64_t, Entry>::iterator it) {
  if (!it->second.client.empty()) {
    const auto c = per_client_.find(it->second.client);
    if (c != per_client_.end() && --c->second <= 0) per_client_.erase(c);
  }
  entries_.erase(it);
}

}  // namespace shimmercal::server
