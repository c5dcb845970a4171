// ncs-bridge-guard: holds the Kobuki's serial device for the whole run and stops the base
// whatever happens to ncs-bridge. See bridge/README.md, "Safety when the bridge dies".
//
//   ncs-bridge-guard --device PATH [--hang-timeout S] [--starve-timeout S] [--hold S] [--priority N] -- ncs-bridge
//   ARGS...
//
// The guard opens the device exclusively (flock + TIOCEXCL; a device held by another run is
// refused naming the holder's pid), commands zero speed, and starts ncs-bridge as its child with
// the open descriptor (NCS_BRIDGE_FD) and one end of a socket pair (NCS_GUARD_FD) on which the
// bridge's serial thread beats every 20 ms. When the child exits, is killed (SIGKILL, abort, OOM)
// or hangs (no beat for --hang-timeout, or for --starve-timeout while the serial thread is runnable
// and gets no CPU: the machine's latency, not a hang; it is then killed), the guard itself commands zero speed
// every 20 ms for --hold seconds on its own descriptor, then exits with the child's status
// (128 + signal for a signal, 124 for a hang). SIGTERM/SIGINT are passed on to the child.
// --tty-workers NICE: the kernel's unbound workers, which move the line's bytes, at that nice value
// while the device is held (the launcher passes -20 in a SCHED_FIFO run; class TtyWorkers).
// If the guard dies, the bridge notices (its beat fails, and PR_SET_PDEATHSIG sends it SIGTERM)
// and stops the base itself: no single process death leaves the base moving.
#include <fcntl.h>
#include <poll.h>
#include <sched.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <dirent.h>
#include <map>
#include <sstream>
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
  say("usage: ncs-bridge-guard --device PATH [--hang-timeout S] [--starve-timeout S] [--hold S] [--priority N] "
      "[--tty-workers NICE] -- ncs-bridge ARGS...");
  std::exit(2);
}

double number(const std::string& opt, const char* v) {
  char* end = nullptr;
  const double d = std::strtod(v, &end);
  if (end == v || *end != '\0' || !(d > 0) || d > 60)
    usage(opt + ": expected a number of seconds in (0, 60], got '" + v + "'");
  return d;
}

int priority(const std::string& opt, const char* v) {
  char* end = nullptr;
  const long p = std::strtol(v, &end, 10);
  if (end == v || *end != '\0' || p < 1 || p > 99)
    usage(opt + ": expected a SCHED_FIFO priority 1..99, got '" + v + "'");
  return static_cast<int>(p);
}

// The whole of a small /proc file; empty when it cannot be read (a thread that ended: no exception,
// as std::ifstream's read of a vanished task throws).
std::string read_file(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) return {};
  std::string all;
  char buf[1024];
  for (ssize_t n; (n = ::read(fd, buf, sizeof buf)) > 0;) all.append(buf, static_cast<std::size_t>(n));
  ::close(fd);
  return all;
}

int nice_value(const std::string& opt, const char* v) {
  char* end = nullptr;
  const long n = std::strtol(v, &end, 10);
  if (end == v || *end != '\0' || n < -20 || n > 0)
    usage(opt + ": expected a nice value -20..0 (0: leave the workers alone), got '" + v + "'");
  return static_cast<int>(n);
}

std::string proc_state(pid_t pid) {
  const std::string all = read_file("/proc/" + std::to_string(pid) + "/stat");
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

// The bridge's serial thread (named "ncs-serial" by bridge_unit.cpp), seen from outside: what the
// guard can say about a silence before it calls it a hang (docs/TOPICS.md, "The bridge under load").
struct SerialThread {
  std::string dir;                         // /proc/<pid>/task/<tid>, empty until found
  std::int64_t run_ns = -1, wait_ns = -1;  // schedstat at the last beat: on a CPU, waiting for one

  bool find(pid_t pid) {
    if (!dir.empty()) return true;
    const std::string tasks = "/proc/" + std::to_string(pid) + "/task";
    DIR* d = ::opendir(tasks.c_str());
    if (!d) return false;
    while (const dirent* e = ::readdir(d)) {
      if (e->d_name[0] == '.') continue;
      const std::string t = tasks + "/" + e->d_name;
      if (read_file(t + "/comm") == "ncs-serial\n") dir = t;
    }
    ::closedir(d);
    return !dir.empty();
  }
  bool schedstat(std::int64_t& run, std::int64_t& wait) const {
    std::istringstream in(read_file(dir + "/schedstat"));
    return static_cast<bool>(in >> run >> wait);
  }
  // At a beat; after a silence, how the thread spent it (the time it waited for a CPU is known only
  // once it ran again).
  std::string at_beat(pid_t pid) {
    std::int64_t run = 0, wait = 0;
    if (!find(pid) || !schedstat(run, wait)) return {};
    std::string spent;
    if (run_ns >= 0)
      spent = std::to_string((run - run_ns) / 1000000) + " ms on a CPU, " + std::to_string((wait - wait_ns) / 1000000) +
              " ms runnable waiting for one";
    run_ns = run;
    wait_ns = wait;
    return spent;
  }
  // The machine holds it, not the bridge: on a CPU for less than a fifth of the silence since its
  // last beat, and either runnable (state R: woken, no CPU given), asleep in its own poll or epoll
  // wait (state S: the serial thread waits at most 20 ms there, so a longer sleep is its timer
  // firing late), or waiting for the kernel's tty worker (state D in __flush_work: that worker runs
  // at normal scheduling and the load starves it; bridge/kobuki/serial_port.hpp). A thread stopped
  // (T), blocked anywhere else (S, D: a deadlock, a blocking call) or spinning (R and on a CPU) is hung.
  bool starved(pid_t pid, std::int64_t silence_ns) {
    if (!find(pid) || run_ns < 0) return false;
    const std::string stat = read_file(dir + "/stat");
    const auto p = stat.rfind(')');
    if (p == std::string::npos || p + 2 >= stat.size()) return false;
    const char state = stat[p + 2];
    const std::string wchan = read_file(dir + "/wchan");
    const bool own_timeout =
        (state == 'S' && (wchan.rfind("poll_schedule_timeout", 0) == 0 || wchan == "do_epoll_wait"));
    const bool tty_worker = state == 'D' && wchan == "__flush_work";  // the kernel's tty worker, itself starved
    if (state != 'R' && !own_timeout && !tty_worker) return false;
    std::int64_t run = 0, wait = 0;
    return schedstat(run, wait) && (run - run_ns) * 5 < silence_ns;
  }
  // One line: its state, where it waits in the kernel, and how it spent the silence.
  std::string describe(pid_t pid) {
    if (!find(pid)) return "the serial thread (ncs-serial) not found";
    const std::string stat = read_file(dir + "/stat");
    const auto p = stat.rfind(')');
    std::string s =
        "serial thread state " + (p == std::string::npos || p + 2 >= stat.size() ? "?" : stat.substr(p + 2, 1));
    std::string wchan = read_file(dir + "/wchan");
    s += ", wchan " + (wchan.empty() || wchan == "0" ? std::string("-") : wchan);
    std::int64_t run = 0, wait = 0;
    if (run_ns >= 0 && schedstat(run, wait))
      s += ", " + std::to_string((run - run_ns) / 1000000) + " ms on a CPU since its last beat";
    std::istringstream stack(read_file(dir + "/stack"));  // root only
    std::string line, frames;
    for (int i = 0; i < 6 && std::getline(stack, line); ++i) {
      const auto sp = line.find(' ');
      frames += (frames.empty() ? "" : " < ") + (sp == std::string::npos ? line : line.substr(sp + 1));
    }
    if (!frames.empty()) s += ", kernel stack " + frames;
    return s;
  }
};

// The kernel's workers of its unbound normal-priority pools ("kworker/uN:M"): they move the bytes of
// a serial line (a USB adapter's or a pseudo-terminal's) into its buffer, at nice 0. Beside a busy
// desktop (a headless chromium and two CPU hogs) they waited up to 100 ms for a CPU, and the base's
// feedback with them; at nice -20 the same line delivered within 3 ms (docs/TOPICS.md, "The bridge
// under load"). While the guard holds the device it raises them (again every second: the pools grow)
// and puts back the nice values it found when it releases it.
class TtyWorkers {
 public:
  explicit TtyWorkers(int nice) : nice_(nice) {}
  bool enabled() const { return nice_ < 0; }
  void raise(std::int64_t now) {
    if (!enabled() || now - last_scan_ < 1000000000LL) return;
    last_scan_ = now;
    DIR* d = ::opendir("/proc");
    if (!d) return;
    bool changed = false;
    while (const dirent* e = ::readdir(d)) {
      char* end = nullptr;
      const long pid = std::strtol(e->d_name, &end, 10);
      if (pid <= 0 || *end != '\0' || old_.count(static_cast<pid_t>(pid))) continue;
      const std::string comm = read_file(std::string("/proc/") + e->d_name + "/comm");
      if (comm.rfind("kworker/u", 0) != 0) continue;  // per-CPU pools and rescuers (kworker/R-) are not the line's
      errno = 0;
      const int was = ::getpriority(PRIO_PROCESS, static_cast<id_t>(pid));
      if (errno != 0 || was <= nice_) continue;  // gone, or a high-priority pool already
      if (::setpriority(PRIO_PROCESS, static_cast<id_t>(pid), nice_) == 0) {
        old_[static_cast<pid_t>(pid)] = was;
        changed = true;
      } else if (!warned_) {
        warned_ = true;
        say("cannot raise the kernel's tty workers to nice " + std::to_string(nice_) + " (" + std::strerror(errno) +
            "): the base's feedback may wait for a CPU on a busy machine");
      }
    }
    ::closedir(d);
    if (changed) record();
    if (!said_ && !old_.empty()) {
      said_ = true;
      say("the kernel's unbound workers (they move the serial line's bytes) at nice " + std::to_string(nice_) +
          " while the device is held (" + std::to_string(old_.size()) + " now)");
    }
  }
  void restore() {
    for (const auto& [pid, was] : old_) {
      if (read_file("/proc/" + std::to_string(pid) + "/comm").rfind("kworker/u", 0) == 0)
        (void)::setpriority(PRIO_PROCESS, static_cast<id_t>(pid), was);
    }
    old_.clear();
    ::unlink(path().c_str());
  }

  // The raised workers and their nice values before, in a file the launcher reads when this guard
  // died without restoring them (tools/ncslib/shm.py, restore_tty_workers): "PID NICE" per line.
  static std::string path() { return "/tmp/ncs-tty-workers-" + std::to_string(getpid()); }
  void record() const {
    std::string text = std::to_string(nice_) + "\n";
    for (const auto& [pid, was] : old_) text += std::to_string(pid) + " " + std::to_string(was) + "\n";
    const std::string tmp = path() + ".tmp";
    const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0644);
    if (fd < 0) return;
    const bool ok = ::write(fd, text.data(), text.size()) == static_cast<ssize_t>(text.size());
    ::close(fd);
    if (ok) ::rename(tmp.c_str(), path().c_str());
  }

 private:
  int nice_;
  std::map<pid_t, int> old_;  // raised worker -> its nice before
  std::int64_t last_scan_ = -2000000000LL;
  bool warned_ = false, said_ = false;
};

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
#ifdef NCS_TEST_HOOKS
    // Negative control (tests/integration/test_fault_matrix.py): a guard that never stops the base.
    static const bool broken = std::getenv("NCS_TEST_BREAK_GUARD_ZERO") != nullptr;
    if (broken) return true;
#endif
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

struct Args {
  std::string device;
  double hang_timeout = 0.15, hold = 1.5;
  double starve_timeout = 0.5;  // how long a starved (runnable, no CPU) serial thread is waited for
  int tty_workers = 0;          // nice for the kernel's unbound workers while the device is held (0: leave them)
  int priority = 0;             // SCHED_FIFO priority of the guard once its child runs (0: normal scheduling)
  char** command = nullptr;     // ncs-bridge ARGS..., null-terminated (argv's tail)
};

Args parse_args(int argc, char** argv) {
  Args a;
  int i = 1;
  for (; i < argc; ++i) {
    const std::string opt = argv[i];
    if (opt == "--") {
      ++i;
      break;
    }
    if (i + 1 >= argc) usage(opt + ": missing value");
    if (opt == "--device")
      a.device = argv[++i];
    else if (opt == "--hang-timeout")
      a.hang_timeout = number(opt, argv[++i]);
    else if (opt == "--tty-workers")
      a.tty_workers = nice_value(opt, argv[++i]);
    else if (opt == "--starve-timeout")
      a.starve_timeout = number(opt, argv[++i]);
    else if (opt == "--hold")
      a.hold = number(opt, argv[++i]);
    else if (opt == "--priority")
      a.priority = priority(opt, argv[++i]);
    else
      usage("unknown option " + opt);
  }
  if (a.device.empty()) usage("--device is required");
  if (i >= argc) usage("missing the command to run after --");
  a.command = argv + i;
  return a;
}

void catch_signals() {
  struct sigaction sa {};
  sa.sa_handler = on_term;
  sigemptyset(&sa.sa_mask);
  for (const int sig : {SIGTERM, SIGINT, SIGHUP, SIGUSR1}) sigaction(sig, &sa, nullptr);
  signal(SIGPIPE, SIG_IGN);
}

// Starts the bridge with the device (NCS_BRIDGE_FD) and the beat socket (NCS_GUARD_FD); -1 on failure.
pid_t start_child(const kb::SerialPort& port, int beat_fd, char** command) {
  const pid_t parent = getpid();
  const pid_t child = fork();
  if (child < 0) {
    say(std::string("error: fork: ") + std::strerror(errno));
    return -1;
  }
  if (child != 0) return child;
  prctl(PR_SET_PDEATHSIG, SIGTERM);  // the bridge stops the base if the guard dies
  if (getppid() != parent) _exit(1);
  for (const int sig : {SIGTERM, SIGINT, SIGHUP, SIGUSR1, SIGPIPE}) signal(sig, SIG_DFL);
  const int dev = ::dup(port.fd());  // without close-on-exec
  const int beat = ::dup(beat_fd);
  if (dev < 0 || beat < 0) _exit(1);
  setenv("NCS_BRIDGE_FD", std::to_string(dev).c_str(), 1);
  setenv("NCS_GUARD_FD", std::to_string(beat).c_str(), 1);
  execvp(command[0], command);
  say(std::string("error: cannot run ") + command[0] + ": " + std::strerror(errno));
  _exit(127);
}

struct Outcome {
  int status = 0;
  bool hung = false, forwarded = false;
  bool starving = false;  // the current silence was found starved (reset by a beat)
  unsigned starved = 0;   // silences past --hang-timeout that were starvation
  std::int64_t longest_starve_ns = 0;
};

// Until the child ends: reads its beats, passes a stop signal on (and kills a child that does not
// exit in time), and kills a hung one (zero commanded first).
Outcome supervise(pid_t child, int beat_fd, const Args& a, const std::string& name, ZeroSender& zeros, Alive& alive,
                  TtyWorkers& workers) {
  Outcome o;
  std::int64_t last_beat = 0, term_at = 0, silent_from = 0;
  bool beats_seen = false, ended_cleanly = false, described = false;
  SerialThread serial;
  for (;;) {
    alive.beat(mono_ns());
    workers.raise(mono_ns());
    pollfd pfd{beat_fd, POLLIN, 0};
    if (::poll(&pfd, 1, 10) > 0 && (pfd.revents & POLLIN)) {
      char buf[64];
      const ssize_t n = ::recv(beat_fd, buf, sizeof buf, MSG_DONTWAIT);
      if (n > 0) {
        last_beat = mono_ns();
        beats_seen = true;
        const std::string spent = serial.at_beat(child);
        if (described)
          say(name + ": its serial thread beats again after " + std::to_string((last_beat - silent_from) / 1000000) +
              " ms (" + spent + ")");
        described = false;
        // The launcher counts the starvations into summary.json ('S', arg: the silence in ms).
        if (o.starving) alive.send('S', static_cast<std::int32_t>((last_beat - silent_from) / 1000000));
        o.starving = false;
        if (std::memchr(buf, 'e', static_cast<std::size_t>(n))) ended_cleanly = true;
      }
    }
    if (::waitpid(child, &o.status, WNOHANG) == child) return o;
    const std::int64_t t = mono_ns();
    if (g_term && !o.forwarded) {
      ::kill(child, g_term);
      o.forwarded = true;
      term_at = t;
    }
    // The bridge stops the base on the signal first thing; one that does not exit in time is killed.
    if (o.forwarded && t - term_at > (g_term == SIGUSR1 ? 1000000000LL : 5000000000LL)) ::kill(child, SIGKILL);
    // A hang: the serial thread stopped beating before it said it ended (a stopped or deadlocked
    // bridge must not come back and move the base: it is killed).
    const double limit = ended_cleanly ? 10.0 : a.hang_timeout;
    // Half-way to a hang: what the thread is doing now (a run that recovers says so too).
    if (beats_seen && !described && !ended_cleanly && t - last_beat > static_cast<std::int64_t>(limit * 0.5e9)) {
      described = true;
      silent_from = last_beat;
      say(name + ": its serial thread silent for " + std::to_string((t - last_beat) / 1000000) +
          " ms: " + serial.describe(child));
    }
    if (beats_seen && t - last_beat > static_cast<std::int64_t>(limit * 1e9)) {
      // Starved, not hung: runnable and given (almost) no CPU since its last beat. The machine holds
      // it (on a kernel without preemption a woken SCHED_FIFO thread waits for the kernel path on
      // its CPU to end; cyclictest shows the same stalls beside the same load): a bridge that is
      // merely late is not killed for it, up to --starve-timeout (docs/TOPICS.md, "The bridge under load").
      const std::int64_t silence = t - last_beat;
      if (!ended_cleanly && silence <= static_cast<std::int64_t>(a.starve_timeout * 1e9) &&
          serial.starved(child, silence)) {
        if (!o.starving) {
          o.starving = true;
          o.starved++;
          say(name + ": its serial thread starved, not hung: silent for " + std::to_string(silence / 1000000) +
              " ms, waiting for a CPU or for its own poll timeout, not running (the machine's latency; killed after " +
              std::to_string(static_cast<int>(a.starve_timeout * 1000)) + " ms)");
        }
        o.longest_starve_ns = std::max(o.longest_starve_ns, silence);
        continue;
      }
      const std::string state = proc_state(child);
      const std::string thread = serial.describe(child);
      zeros.send();
      ::kill(child, SIGKILL);
      ::waitpid(child, &o.status, 0);
      o.hung = true;
      say(name + " (pid " + std::to_string(child) + ") hung: its serial thread was silent for " +
          std::to_string(silence / 1000000) + " ms; process state " + state + " (" + thread + "); killed it");
      return o;
    }
  }
}

// The guard's exit code (the child's: 128 + signal, 124 for a hang) and what happened, in words.
int exit_code(const Outcome& o, std::string& what) {
  if (o.hung) {
    what = "hung";
    return 124;
  }
  if (WIFSIGNALED(o.status)) {
    what = std::string("was killed by signal SIG") + sigabbrev_np(WTERMSIG(o.status));
    return 128 + WTERMSIG(o.status);
  }
  if (!WIFEXITED(o.status)) return 0;
  const int code = WEXITSTATUS(o.status);
  what = "exited with code " + std::to_string(code);
  if (code > 128 && code < 160) what += std::string(" (stopped by SIG") + sigabbrev_np(code - 128) + ")";
  return code;
}

// Commands zero every 20 ms for secs seconds, draining the feedback nobody reads any more.
void hold_zero(ZeroSender& zeros, Alive& alive, double secs) {
  const std::int64_t until = mono_ns() + static_cast<std::int64_t>(secs * 1e9);
  while (mono_ns() < until) {
    zeros.send();
    zeros.drain();  // the bridge is gone: feedback nobody reads would fill the line's buffer
    alive.beat(mono_ns());
    ::usleep(20000);
  }
  zeros.send();
}

}  // namespace

int main(int argc, char** argv) {
  const Args a = parse_args(argc, argv);
  Alive alive;
  if (const char* v = std::getenv("NCS_ALIVE_FD")) alive.fd = std::atoi(v);

  kb::SerialPort port;
  try {
    port.open(a.device);  // exclusive: flock + TIOCEXCL
  } catch (const kb::SerialError& e) {
    say(std::string("error: bridge.device '") + a.device +
        "': " + (e.kind() == kb::SerialError::Kind::Busy ? "refused: " : "cannot open: ") + e.what());
    return 1;
  }
  ZeroSender zeros(port, a.device);
  zeros.send();  // a known state before anything else: stopped

  int sv[2];
  if (::socketpair(AF_UNIX, SOCK_STREAM | SOCK_CLOEXEC, 0, sv) != 0) {
    say(std::string("error: socketpair: ") + std::strerror(errno));
    return 1;
  }
  catch_signals();
  const pid_t child = start_child(port, sv[1], a.command);
  if (child < 0) return 1;
  ::close(sv[1]);
  // Above everything of the run (the bridge's serial thread included): a busy machine must not
  // delay the guard's watch (set after the fork: the bridge sets its own scheduling).
  if (a.priority > 0) {
    sched_param sp{};
    sp.sched_priority = a.priority;
    if (sched_setscheduler(0, SCHED_FIFO, &sp) != 0)
      say("--priority " + std::to_string(a.priority) + ": SCHED_FIFO refused (" + std::strerror(errno) +
          "); going on with normal scheduling");
  }
  alive.send('C', child);
  const std::string name = std::string(a.command[0]).substr(std::string(a.command[0]).rfind('/') + 1);
  say("holding " + a.device + " for " + name + " (pid " + std::to_string(child) + "); hang timeout " +
      std::to_string(static_cast<int>(a.hang_timeout * 1000)) + " ms");

  TtyWorkers workers(a.tty_workers);
  workers.raise(mono_ns());
  const Outcome o = supervise(child, sv[0], a, name, zeros, alive, workers);
  std::string what;
  const int code = exit_code(o, what);
  // The launcher hears at once that the bridge failed ('X', arg = this guard's exit code), not
  // only when the hold below is over: the bridge's failure is then what the run is stopped for,
  // not whatever a peer suffers meanwhile (a peer blocked on the dead bridge's shared memory).
  if (code != 0) alive.send('X', code);
  // After a stop asked by the launcher the bridge has stopped the base itself: a short hold.
  const double secs = code == 0 ? 0.2 : o.forwarded && !o.hung ? 0.1 : a.hold;
  if (code != 0)
    say(name + " (pid " + std::to_string(child) + ") " + what + ": commanding zero speed on " + a.device + " for " +
        std::to_string(secs).substr(0, 4) + " s");
  hold_zero(zeros, alive, secs);
  workers.restore();
  if (o.starved)
    say("the serial thread was starved (runnable without a CPU past the hang timeout) " + std::to_string(o.starved) +
        " time(s), the longest " + std::to_string(o.longest_starve_ns / 1000000) + " ms");
  say("sent " + std::to_string(zeros.sent()) + " zero-speed commands; releasing " + a.device);
  alive.send('E');
  return code;
}
