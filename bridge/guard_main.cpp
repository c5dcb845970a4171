// ncs-bridge-guard: holds the Kobuki's serial device for the whole run and stops the base
// whatever happens to ncs-bridge. See bridge/README.md, "Safety when the bridge dies".
//
//   ncs-bridge-guard --device PATH [--hang-timeout S] [--hold S] -- ncs-bridge ARGS...
//
// The guard opens the device exclusively (flock + TIOCEXCL; a device held by another run is
// refused naming the holder's pid), commands zero speed, and starts ncs-bridge as its child with
// the open descriptor (NCS_BRIDGE_FD) and one end of a socket pair (NCS_GUARD_FD) on which the
// bridge's serial thread beats every 20 ms. When the child exits, is killed (SIGKILL, abort, OOM)
// or hangs (no beat for --hang-timeout; it is then killed), the guard itself commands zero speed
// every 20 ms for --hold seconds on its own descriptor, then exits with the child's status
// (128 + signal for a signal, 124 for a hang). SIGTERM/SIGINT are passed on to the child.
// If the guard dies, the bridge notices (its beat fails, and PR_SET_PDEATHSIG sends it SIGTERM)
// and stops the base itself: no single process death leaves the base moving.
#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <string>
#include <vector>

#include "bridge/kobuki/kobuki_protocol.hpp"
#include "bridge/kobuki/serial_port.hpp"

namespace {

namespace kb = ncs::kobuki;

volatile sig_atomic_t g_term = 0;  // the signal to pass on to the child (SIGTERM, or SIGUSR1: fast stop)
extern "C" void on_term(int sig) { g_term = sig == SIGUSR1 ? SIGUSR1 : SIGTERM; }

std::int64_t mono_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

void say(const std::string& msg) {
  const std::string line = "ncs-bridge-guard: " + msg + "\n";
  (void)!::write(2, line.data(), line.size());
}

[[noreturn]] void usage(const std::string& msg) {
  say(msg);
  say("usage: ncs-bridge-guard --device PATH [--hang-timeout S] [--hold S] -- ncs-bridge ARGS...");
  std::exit(2);
}

double number(const std::string& opt, const char* v) {
  char* end = nullptr;
  const double d = std::strtod(v, &end);
  if (end == v || *end != '\0' || !(d > 0) || d > 60) usage(opt + ": expected a number of seconds in (0, 60], got '" + v + "'");
  return d;
}

std::string proc_state(pid_t pid) {
  std::ifstream f("/proc/" + std::to_string(pid) + "/stat");
  std::string all((std::istreambuf_iterator<char>(f)), std::istreambuf_iterator<char>());
  const auto p = all.rfind(')');
  if (p == std::string::npos || p + 2 >= all.size()) return "unknown";
  const char s = all[p + 2];
  switch (s) {
    case 'T': return "T (stopped, e.g. SIGSTOP)";
    case 't': return "t (stopped by a tracer)";
    case 'D': return "D (uninterruptible sleep)";
    case 'R': return "R (running)";
    case 'S': return "S (sleeping)";
    case 'Z': return "Z (zombie)";
    default: return std::string(1, s);
  }
}

// Liveness records to the launcher (NCS_ALIVE_FD), the same 16-byte records as every process.
struct Alive {
  int fd = -1;
  std::int64_t last = 0;
  void send(std::int32_t kind, std::int32_t arg = 0) {
    if (fd < 0) return;
    const std::int32_t rec[4] = {static_cast<std::int32_t>(getpid()), kind, arg, 0};
    (void)!::write(fd, rec, sizeof rec);
  }
  void beat(std::int64_t now) {
    if (now - last < 100000000LL) return;
    last = now;
    send('A');
  }
};

class ZeroSender {
 public:
  ZeroSender(kb::SerialPort& port, std::string path) : port_(port), path_(std::move(path)) {}
  // One BaseControl(0, 0); on a lost line, tries to open the device again (a replugged USB cable).
  bool send() {
    if (!port_.is_open()) {
      try {
        port_.open(path_);
      } catch (const std::exception&) {
        return false;
      }
    }
    try {
      const kb::Bytes b = kb::encode_base_control(0, 0);
      port_.write_all(b.data(), b.size(), std::chrono::milliseconds(20));
      sent_++;
      return true;
    } catch (const std::exception& e) {
      if (!warned_) say(std::string("cannot command zero speed: ") + e.what());
      warned_ = true;
      return false;
    }
  }
  void drain() {
    std::uint8_t buf[512];
    while (port_.is_open()) {
      const kb::ReadResult r = port_.read(buf, sizeof buf, std::chrono::milliseconds(0));
      if (!r) break;
    }
  }
  unsigned long sent() const { return sent_; }

 private:
  kb::SerialPort& port_;
  std::string path_;
  unsigned long sent_ = 0;
  bool warned_ = false;
};

}  // namespace

int main(int argc, char** argv) {
  std::string device;
  double hang_timeout = 0.15, hold = 1.5;
  int i = 1;
  for (; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--") {
      ++i;
      break;
    }
    if (i + 1 >= argc) usage(a + ": missing value");
    if (a == "--device")
      device = argv[++i];
    else if (a == "--hang-timeout")
      hang_timeout = number(a, argv[++i]);
    else if (a == "--hold")
      hold = number(a, argv[++i]);
    else
      usage("unknown option " + a);
  }
  if (device.empty()) usage("--device is required");
  if (i >= argc) usage("missing the command to run after --");

  Alive alive;
  if (const char* v = std::getenv("NCS_ALIVE_FD")) alive.fd = std::atoi(v);

  kb::SerialPort port;
  try {
    port.open(device);  // exclusive: flock + TIOCEXCL
  } catch (const kb::SerialError& e) {
    say(std::string("error: bridge.device '") + device + "': " +
        (e.kind() == kb::SerialError::Kind::Busy ? "refused: " : "cannot open: ") + e.what());
    return 1;
  }
  ZeroSender zeros(port, device);
  zeros.send();  // a known state before anything else: stopped

  int sv[2];
  if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv) != 0) {
    say(std::string("error: socketpair: ") + std::strerror(errno));
    return 1;
  }
  struct sigaction sa {};
  sa.sa_handler = on_term;
  sigemptyset(&sa.sa_mask);
  sigaction(SIGTERM, &sa, nullptr);
  sigaction(SIGINT, &sa, nullptr);
  sigaction(SIGHUP, &sa, nullptr);
  sigaction(SIGUSR1, &sa, nullptr);
  signal(SIGPIPE, SIG_IGN);

  const pid_t parent = getpid();
  const pid_t child = fork();
  if (child < 0) {
    say(std::string("error: fork: ") + std::strerror(errno));
    return 1;
  }
  if (child == 0) {
    prctl(PR_SET_PDEATHSIG, SIGTERM);  // the bridge stops the base if the guard dies
    if (getppid() != parent) _exit(1);
    signal(SIGTERM, SIG_DFL);
    signal(SIGINT, SIG_DFL);
    signal(SIGHUP, SIG_DFL);
    signal(SIGUSR1, SIG_DFL);
    signal(SIGPIPE, SIG_DFL);
    const int dev = ::dup(port.fd());  // without close-on-exec
    const int beat = ::dup(sv[1]);
    if (dev < 0 || beat < 0) _exit(1);
    setenv("NCS_BRIDGE_FD", std::to_string(dev).c_str(), 1);
    setenv("NCS_GUARD_FD", std::to_string(beat).c_str(), 1);
    execvp(argv[i], argv + i);
    say(std::string("error: cannot run ") + argv[i] + ": " + std::strerror(errno));
    _exit(127);
  }
  ::close(sv[1]);
  alive.send('C', child);
  const std::string name = std::string(argv[i]).substr(std::string(argv[i]).rfind('/') + 1);
  say("holding " + device + " for " + name + " (pid " + std::to_string(child) + "); hang timeout " +
      std::to_string(static_cast<int>(hang_timeout * 1000)) + " ms");

  std::int64_t last_beat = 0, term_at = 0;
  bool beats_seen = false, ended_cleanly = false, hung = false, forwarded = false;
  int status = 0;
  for (;;) {
    const std::int64_t now = mono_ns();
    alive.beat(now);
    pollfd pfd{sv[0], POLLIN, 0};
    if (::poll(&pfd, 1, 10) > 0 && (pfd.revents & POLLIN)) {
      char buf[64];
      const ssize_t n = ::recv(sv[0], buf, sizeof buf, MSG_DONTWAIT);
      if (n > 0) {
        last_beat = mono_ns();
        beats_seen = true;
        if (std::memchr(buf, 'e', static_cast<std::size_t>(n))) ended_cleanly = true;
      }
    }
    const pid_t w = ::waitpid(child, &status, WNOHANG);
    if (w == child) break;
    const std::int64_t t = mono_ns();
    if (g_term && !forwarded) {
      ::kill(child, g_term);
      forwarded = true;
      term_at = t;
    }
    // The bridge stops the base on the signal first thing; one that does not exit in time is killed.
    if (forwarded && t - term_at > (g_term == SIGUSR1 ? 1000000000LL : 5000000000LL)) ::kill(child, SIGKILL);
    // A hang: the serial thread stopped beating before it said it ended (a stopped or deadlocked
    // bridge must not come back and move the base: it is killed).
    const double limit = ended_cleanly ? 10.0 : hang_timeout;
    if (beats_seen && t - last_beat > static_cast<std::int64_t>(limit * 1e9)) {
      const std::string state = proc_state(child);
      zeros.send();
      ::kill(child, SIGKILL);
      ::waitpid(child, &status, 0);
      hung = true;
      say(name + " (pid " + std::to_string(child) + ") hung: its serial thread was silent for " +
          std::to_string((t - last_beat) / 1000000) + " ms; process state " + state + "; killed it");
      break;
    }
  }

  int code = 0;
  std::string what;
  if (hung) {
    code = 124;
    what = "hung";
  } else if (WIFSIGNALED(status)) {
    code = 128 + WTERMSIG(status);
    what = std::string("was killed by signal SIG") + sigabbrev_np(WTERMSIG(status));
  } else if (WIFEXITED(status)) {
    code = WEXITSTATUS(status);
    what = "exited with code " + std::to_string(code);
    if (code > 128 && code < 160) what += std::string(" (stopped by SIG") + sigabbrev_np(code - 128) + ")";
  }
  // The launcher hears at once that the bridge failed ('X', arg = this guard's exit code), not
  // only when the hold below is over: the bridge's failure is then what the run is stopped for,
  // not whatever a peer suffers meanwhile (a peer blocked on the dead bridge's shared memory).
  if (code != 0) alive.send('X', code);
  // After a stop asked by the launcher the bridge has stopped the base itself: a short hold.
  const double secs = code == 0 ? 0.2 : forwarded && !hung ? 0.1 : hold;
  if (code != 0)
    say(name + " (pid " + std::to_string(child) + ") " + what + ": commanding zero speed on " + device + " for " +
        std::to_string(secs).substr(0, 4) + " s");
  const std::int64_t until = mono_ns() + static_cast<std::int64_t>(secs * 1e9);
  while (mono_ns() < until) {
    zeros.send();
    zeros.drain();  // the bridge is gone: feedback nobody reads would fill the line's buffer
    alive.beat(mono_ns());
    ::usleep(20000);
  }
  zeros.send();
  say("sent " + std::to_string(zeros.sent()) + " zero-speed commands; releasing " + device);
  alive.send('E');
  return code;
}
