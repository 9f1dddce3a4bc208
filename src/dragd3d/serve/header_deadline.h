// The deadline for a request's headers (docs/serve.md "Security", limits). cpp-httplib times out
// each read, not the request: a client that sends its headers a byte at a time, each byte within
// the read timeout, would hold its connection's thread for ever, and enough of them would starve
// the server. HeaderDeadlines watches the connections of one listening port: from the moment a
// connection is accepted, and again from the end of each answer on a kept-alive connection, its
// next request's headers must have arrived within `allowance`, or the watch shuts the socket
// down (the blocked read returns, httplib closes the connection and frees its thread). A request
// whose headers arrived is not watched (its body has its own deadline; event streams run on).
//
// Plain POSIX: the accepted socket is found in /proc/self/fd (the only socket on the port that
// the watch does not know yet; httplib hands its task queue no descriptor), the connection's
// thread binds to its entry, and the request hooks (pre-routing, logger) run on that thread.
#pragma once

#include <sys/socket.h>

#include <chrono>
#include <condition_variable>
#include <cstdint>
#include <map>
#include <mutex>
#include <thread>

namespace dragd3d::serve {

class HeaderDeadlines {
 public:
  using Clock = std::chrono::steady_clock;
  /// `allowance`: how long a connection may take to deliver a request's headers, counted from
  /// its accept or the end of its previous answer (the idle wait of keep-alive included).
  explicit HeaderDeadlines(std::chrono::milliseconds allowance);
  ~HeaderDeadlines();  ///< stops the watch (connections still open are no longer watched)
  HeaderDeadlines(const HeaderDeadlines&) = delete;
  HeaderDeadlines& operator=(const HeaderDeadlines&) = delete;

  /// On the listening thread, right after an accept on local `port`: the new connection's id
  /// (its deadline starts now), or 0 when no new socket on the port was found.
  uint64_t accepted(int port);
  /// On the connection's thread: `id` (from accepted()) is this thread's connection until
  /// closed(). 0 binds nothing.
  static void bind_thread(uint64_t id);
  /// On the connection's thread, when its request's headers have been parsed.
  void headers_received();
  /// On the connection's thread, when an answer has been written: the next headers' deadline
  /// starts.
  void answered();
  /// On the connection's thread, after httplib closed the socket.
  void closed();

  /// Connections shut down by the watch so far.
  int64_t dropped() const;

 private:
  struct Connection {
    int fd = -1;
    sockaddr_storage peer{};
    socklen_t peer_len = 0;
    bool waiting = true;  // for a request's headers
    Clock::time_point since;
  };
  void watch();

  const std::chrono::milliseconds allowance_;
  mutable std::mutex m_;
  std::condition_variable cv_;
  std::map<uint64_t, Connection> open_;
  uint64_t next_id_ = 1;
  int64_t dropped_ = 0;
  bool stop_ = false;
  std::thread watcher_;
};

}  // namespace dragd3d::serve
