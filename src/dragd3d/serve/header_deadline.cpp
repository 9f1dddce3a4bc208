#include "dragd3d/serve/header_deadline.h"

#include <dirent.h>
#include <netinet/in.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cstdlib>
#include <cstring>

namespace dragd3d::serve {

namespace {

thread_local uint64_t t_connection = 0;

int local_port(int fd) {
  sockaddr_storage a{};
  socklen_t len = sizeof a;
  if (::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0) return -1;
  if (a.ss_family == AF_INET) return ntohs(reinterpret_cast<const sockaddr_in&>(a).sin_port);
  if (a.ss_family == AF_INET6) return ntohs(reinterpret_cast<const sockaddr_in6&>(a).sin6_port);
  return -1;
}

bool peer_of(int fd, sockaddr_storage& peer, socklen_t& len) {
  len = sizeof peer;
  return ::getpeername(fd, reinterpret_cast<sockaddr*>(&peer), &len) == 0;
}

bool same_peer(const sockaddr_storage& a, socklen_t la, const sockaddr_storage& b, socklen_t lb) {
  return la == lb && std::memcmp(&a, &b, la) == 0;
}

}  // namespace

HeaderDeadlines::HeaderDeadlines(std::chrono::milliseconds allowance)
    : allowance_(allowance), watcher_([this] { watch(); }) {}

HeaderDeadlines::~HeaderDeadlines() {
  {
    std::lock_guard<std::mutex> lock(m_);
    stop_ = true;
  }
  cv_.notify_all();
  watcher_.join();
}

uint64_t HeaderDeadlines::accepted(int port) {
  std::lock_guard<std::mutex> lock(m_);
  DIR* dir = ::opendir("/proc/self/fd");
  if (!dir) return 0;
  const int own = ::dirfd(dir);
  uint64_t id = 0;
  while (const dirent* e = ::readdir(dir)) {
    char* end = nullptr;
    const long fd = std::strtol(e->d_name, &end, 10);
    if (end == e->d_name || *end != '\0' || fd == own) continue;
    struct stat st {};
    if (::fstat(static_cast<int>(fd), &st) != 0 || !S_ISSOCK(st.st_mode)) continue;
    Connection c;
    c.fd = static_cast<int>(fd);
    if (local_port(c.fd) != port || !peer_of(c.fd, c.peer, c.peer_len)) continue;  // the listener has no peer
    bool known = false;
    for (auto& [k, o] : open_) {
      if (o.fd != c.fd) continue;
      if (same_peer(o.peer, o.peer_len, c.peer, c.peer_len)) known = true;
      else o.fd = -1;  // closed, and its number taken by this one: never shut down again
    }
    if (known || id != 0) continue;
    c.since = Clock::now();
    id = next_id_++;
    open_.emplace(id, c);
  }
  ::closedir(dir);
  return id;
}

void HeaderDeadlines::bind_thread(uint64_t id) { t_connection = id; }

void HeaderDeadlines::headers_received() {
  std::lock_guard<std::mutex> lock(m_);
  const auto it = open_.find(t_connection);
  if (it != open_.end()) it->second.waiting = false;
}

void HeaderDeadlines::answered() {
  std::lock_guard<std::mutex> lock(m_);
  const auto it = open_.find(t_connection);
  if (it == open_.end()) return;
  it->second.waiting = true;
  it->second.since = Clock::now();
}

void HeaderDeadlines::closed() {
  std::lock_guard<std::mutex> lock(m_);
  open_.erase(t_connection);
}

int64_t HeaderDeadlines::dropped() const {
  std::lock_guard<std::mutex> lock(m_);
  return dropped_;
}

void HeaderDeadlines::watch() {
  std::unique_lock<std::mutex> lock(m_);
  while (!stop_) {
    cv_.wait_for(lock, std::chrono::milliseconds(200));
    const Clock::time_point now = Clock::now();
    for (auto& [id, c] : open_) {
      if (c.fd < 0 || !c.waiting || now - c.since < allowance_) continue;
      sockaddr_storage peer{};
      socklen_t len = 0;
      // Still the same connection (a closed number may already be another's): shut it down.
      if (peer_of(c.fd, peer, len) && same_peer(peer, len, c.peer, c.peer_len)) {
        ::shutdown(c.fd, SHUT_RDWR);
        ++dropped_;
      }
      c.fd = -1;
    }
  }
}

}  // namespace dragd3d::serve
