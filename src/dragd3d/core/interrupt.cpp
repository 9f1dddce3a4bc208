#include "dragd3d/core/interrupt.h"

#include <signal.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <cstdint>
#include <cstring>

namespace dragd3d {

namespace {

std::atomic<int> g_signal{0};      // the signal that asked to stop; -1: request_interrupt()
std::atomic<int> g_armed{0};       // live InterruptibleScopes: check points throw
std::atomic<int> g_handled{0};     // live InterruptHandledScopes: signals only set the flag
std::atomic<int> g_signals_seen{0};
std::atomic<bool> g_inherited_ignored[2] = {false, false};  // SIGINT, SIGTERM: SIG_IGN before install

constexpr size_t kSlots = 256, kPathBytes = 4096;
struct Slot {
  std::atomic<bool> used{false};
  char path[kPathBytes];
};
std::array<Slot, kSlots> g_temporaries;
// Writers (any thread) take this spin lock; the signal handler only reads `used` and the path.
std::atomic_flag g_registry_lock = ATOMIC_FLAG_INIT;
struct RegistryLock {
  RegistryLock() {
    while (g_registry_lock.test_and_set(std::memory_order_acquire)) {
    }
  }
  ~RegistryLock() { g_registry_lock.clear(std::memory_order_release); }
};

void remove_all_registered() {
  for (Slot& s : g_temporaries)
    if (s.used.load(std::memory_order_acquire)) ::unlink(s.path);  // async-signal-safe
}

std::atomic<int64_t> g_last_signal_ns{0};

extern "C" void on_interrupt_signal(int sig) {
  // Signals within 0.5 s of the previous one count once: Ctrl-C reaches batch's children both
  // from the terminal (the process group) and forwarded by batch.
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);  // async-signal-safe
  const int64_t now = int64_t{ts.tv_sec} * 1'000'000'000 + ts.tv_nsec;
  const int64_t last = g_last_signal_ns.exchange(now);
  const int seen = last != 0 && now - last < 500'000'000 ? std::max(1, g_signals_seen.load())
                                                          : g_signals_seen.fetch_add(1) + 1;
  if (g_handled.load() > 0 && seen < 3) {
    int expected = 0;
    g_signal.compare_exchange_strong(expected, sig);
    return;
  }
  // Nobody polls (or the third signal): do as without a handler (ignore a signal the process
  // inherited as ignored), leaving no temporary file.
  if (seen < 3 && g_inherited_ignored[sig == SIGINT ? 0 : 1].load()) return;
  remove_all_registered();
  struct sigaction dfl {};
  dfl.sa_handler = SIG_DFL;
  sigemptyset(&dfl.sa_mask);
  sigaction(sig, &dfl, nullptr);
  sigset_t unblock;
  sigemptyset(&unblock);
  sigaddset(&unblock, sig);
  sigprocmask(SIG_UNBLOCK, &unblock, nullptr);
  raise(sig);
}

}  // namespace

void install_interrupt_handlers(bool ignore_inherited) {
  for (const int sig : {SIGINT, SIGTERM}) {
    struct sigaction old {};
    sigaction(sig, nullptr, &old);
    if (old.sa_handler == SIG_IGN) {
      if (ignore_inherited) continue;
      g_inherited_ignored[sig == SIGINT ? 0 : 1].store(true);
    }
    struct sigaction sa {};
    sa.sa_handler = on_interrupt_signal;
    sigemptyset(&sa.sa_mask);
    sa.sa_flags = SA_RESTART;
    sigaction(sig, &sa, nullptr);
  }
}

bool interrupt_requested() { return g_signal.load(std::memory_order_relaxed) != 0; }

int interrupt_signal() {
  const int s = g_signal.load();
  return s > 0 ? s : 0;
}

void request_interrupt(int signal) {
  int expected = 0;
  g_signal.compare_exchange_strong(expected, signal > 0 ? signal : -1);
}

void clear_interrupt() {
  g_signal.store(0);
  g_signals_seen.store(0);
  g_last_signal_ns.store(0);
}

void throw_if_interrupted() {
  if (g_signal.load(std::memory_order_relaxed) != 0 && g_armed.load(std::memory_order_relaxed) > 0)
    throw Interrupted(interrupt_signal());
}

InterruptHandledScope::InterruptHandledScope() { g_handled.fetch_add(1); }
InterruptHandledScope::~InterruptHandledScope() { g_handled.fetch_sub(1); }

InterruptibleScope::InterruptibleScope() { g_armed.fetch_add(1); }
InterruptibleScope::~InterruptibleScope() { g_armed.fetch_sub(1); }

void register_temporary(const std::filesystem::path& tmp) {
  const std::string& p = tmp.native();
  if (p.size() >= kPathBytes) return;
  RegistryLock lock;
  for (Slot& s : g_temporaries)
    if (!s.used.load(std::memory_order_relaxed)) {
      std::memcpy(s.path, p.c_str(), p.size() + 1);
      s.used.store(true, std::memory_order_release);  // published after its path
      return;
    }
}

void unregister_temporary(const std::filesystem::path& tmp) {
  const std::string& p = tmp.native();
  RegistryLock lock;
  for (Slot& s : g_temporaries)
    if (s.used.load(std::memory_order_relaxed) && std::strcmp(s.path, p.c_str()) == 0) {
      s.used.store(false, std::memory_order_release);
      return;
    }
}

void remove_registered_temporaries() { remove_all_registered(); }

}  // namespace dragd3d
