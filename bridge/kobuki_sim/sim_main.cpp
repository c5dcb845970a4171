// ncs-kobuki-sim: a simulated Kobuki / QBot 2e base on a pseudo-terminal. See bridge/README.md.
#include <poll.h>
#include <unistd.h>

#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <iostream>
#include <chrono>
#include <string>

#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "bridge/kobuki_sim/base_simulator.hpp"

namespace {

ncs::kobuki::BaseSimulator* g_sim = nullptr;
volatile std::sig_atomic_t g_signalled = 0;
double g_linger = 0.0;

// With --linger, a signal does not end the base at once: like a real base, it outlives the host
// software, so whatever stops it last is still received and logged.
extern "C" void on_signal(int) {
  g_signalled = 1;
  if (g_sim && g_linger <= 0.0) g_sim->request_stop();
}

const char* kUsage =
    "usage: ncs-kobuki-sim [options]\n"
    "Simulated Kobuki (QBot 2e) base on a pseudo-terminal: speaks the serial protocol from the base side.\n"
    "\n"
    "  --link PATH            create symlink PATH -> pty slave (e.g. /tmp/kobuki0), removed on exit\n"
    "  --print-path           print the slave path as the first line of stdout (and again after reconnect)\n"
    "  --log FILE             CSV of every BaseControl received: mono_ns,speed_mm_s,radius_mm\n"
    "                         (mono_ns = CLOCK_MONOTONIC nanoseconds at reception)\n"
    "  --control FIFO         read fault-injection lines from FIFO (created if missing, removed on exit)\n"
    "  --stdin-control        also read fault-injection lines from stdin\n"
    "  --initial-encoder L,R  initial encoder values 0..65535 (e.g. 65000,500 to test wrap-around)\n"
    "  --rate HZ              feedback rate (default 50)\n"
    "  --accel A              wheel acceleration limit m/s^2 (default 0.5, 0 = none)\n"
    "  --tau S                first-order motor lag time constant s (default 0.05, 0 = none)\n"
    "  --max-speed V          wheel speed limit m/s (default 0.7)\n"
    "  --unknown-every N      add an unknown sub-payload every N packets (default 7, 0 = never)\n"
    "  --cmd-timeout S        stop the wheels if no BaseControl for S seconds (default 0 = never,\n"
    "                         like the worst real base: it keeps the last command forever)\n"
    "  --linger S             on SIGINT/SIGTERM/SIGHUP keep running (and logging) until the client\n"
    "                         closes the line or S seconds have passed (default 0: stop at once)\n"
    "  --battery V            reported battery voltage (default 16.5)\n"
    "  --seed N               random seed for garbage / unknown payloads (default 12345)\n"
    "  --quiet                only warnings and errors on stderr\n"
    "  -h, --help\n"
    "\n"
    "Control lines: garbage N | corrupt N | drop N | bump [S] | wheeldrop [S] | cliff [S] |\n"
    "               silent [S] | resume | disconnect | reconnect | encoder L,R | quit\n"
    "Exit: SIGINT/SIGTERM/SIGHUP or 'quit'. Exit status 0 on clean exit, 2 on bad usage, 1 on error.\n";

[[noreturn]] void usage_error(const std::string& msg) {
  std::cerr << "ncs-kobuki-sim: " << msg << "\n\n" << kUsage;
  std::exit(2);
}

double to_double(const std::string& opt, const std::string& v) {
  char* end = nullptr;
  const double d = std::strtod(v.c_str(), &end);
  if (end == v.c_str() || *end != '\0') usage_error(opt + ": expected a number, got '" + v + "'");
  return d;
}

unsigned long to_ulong(const std::string& opt, const std::string& v) {
  char* end = nullptr;
  if (v.empty() || v[0] == '-') usage_error(opt + ": expected a non-negative integer, got '" + v + "'");
  const unsigned long u = std::strtoul(v.c_str(), &end, 10);
  if (end == v.c_str() || *end != '\0') usage_error(opt + ": expected a non-negative integer, got '" + v + "'");
  return u;
}

struct Options {
  bool print_path = false, stdin_control = false, quiet = false;
};

// Fills cfg from the command line; exits 0 after --help, 2 on bad usage.
Options parse_options(int argc, char** argv, ncs::kobuki::SimConfig& cfg) {
  Options o;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto val = [&]() -> std::string {
      if (i + 1 >= argc) usage_error(a + ": missing value");
      return argv[++i];
    };
    if (a == "-h" || a == "--help") {
      std::cout << kUsage;
      std::exit(0);
    } else if (a == "--link") {
      cfg.link_path = val();
    } else if (a == "--print-path") {
      o.print_path = true;
    } else if (a == "--log") {
      cfg.log_path = val();
    } else if (a == "--control") {
      cfg.control_path = val();
    } else if (a == "--stdin-control") {
      o.stdin_control = true;
    } else if (a == "--initial-encoder") {
      const std::string v = val();
      const auto comma = v.find(',');
      if (comma == std::string::npos) usage_error("--initial-encoder: expected L,R, got '" + v + "'");
      const unsigned long l = to_ulong(a, v.substr(0, comma)), r = to_ulong(a, v.substr(comma + 1));
      if (l > 65535 || r > 65535) usage_error("--initial-encoder: values must be 0..65535, got '" + v + "'");
      cfg.drive.initial_left = static_cast<std::uint16_t>(l);
      cfg.drive.initial_right = static_cast<std::uint16_t>(r);
    } else if (a == "--rate") {
      cfg.feedback_hz = to_double(a, val());
    } else if (a == "--accel") {
      cfg.drive.accel = to_double(a, val());
    } else if (a == "--tau") {
      cfg.drive.tau = to_double(a, val());
    } else if (a == "--max-speed") {
      cfg.drive.max_speed = to_double(a, val());
    } else if (a == "--unknown-every") {
      cfg.unknown_every = static_cast<unsigned>(to_ulong(a, val()));
    } else if (a == "--cmd-timeout") {
      cfg.cmd_timeout = to_double(a, val());
      if (!(cfg.cmd_timeout >= 0.0 && cfg.cmd_timeout <= 60.0)) usage_error("--cmd-timeout: expected 0..60 s");
    } else if (a == "--linger") {
      g_linger = to_double(a, val());
      if (!(g_linger >= 0.0 && g_linger <= 60.0)) usage_error("--linger: expected 0..60 s");
    } else if (a == "--battery") {
      const double v = to_double(a, val());
      if (!(v >= 0.0 && v <= 25.5)) usage_error("--battery: expected 0..25.5 V, got " + std::to_string(v));
      cfg.battery = static_cast<std::uint8_t>(v * 10.0 + 0.5);
    } else if (a == "--seed") {
      cfg.seed = static_cast<std::uint32_t>(to_ulong(a, val()));
    } else if (a == "--quiet") {
      o.quiet = true;
    } else {
      usage_error("unknown option '" + a + "'");
    }
  }
  return o;
}

// Control lines from stdin (--stdin-control) until the simulator stops; a signal with --linger
// stops it once the client closed the line or the linger time is over.
void serve(ncs::kobuki::BaseSimulator& sim, bool stdin_control) {
  std::string pending;
  bool stdin_open = stdin_control;
  std::chrono::steady_clock::time_point signalled_at{};
  while (!sim.stopped()) {
    if (g_signalled && g_linger > 0.0) {
      const auto now = std::chrono::steady_clock::now();
      if (signalled_at == std::chrono::steady_clock::time_point{}) signalled_at = now;
      if (!sim.stats().client_connected || now - signalled_at > std::chrono::duration<double>(g_linger))
        sim.request_stop();
    }
    pollfd p{STDIN_FILENO, POLLIN, 0};
    const int pr = ::poll(&p, stdin_open ? 1 : 0, 100);
    if (pr <= 0 || !(p.revents & (POLLIN | POLLHUP))) continue;
    char buf[512];
    const ssize_t n = ::read(STDIN_FILENO, buf, sizeof buf);
    if (n <= 0) {
      stdin_open = false;
      continue;
    }
    pending.append(buf, static_cast<std::size_t>(n));
    for (std::size_t nl; (nl = pending.find('\n')) != std::string::npos;) {
      const std::string r = sim.control(pending.substr(0, nl));
      pending.erase(0, nl + 1);
      if (r != "ok") spdlog::warn("{}", r);
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  ncs::kobuki::SimConfig cfg;
  const Options o = parse_options(argc, argv, cfg);

  // Logs go to stderr: stdout carries only the slave path lines.
  auto logger = spdlog::stderr_color_mt("kobuki-sim");
  spdlog::set_default_logger(logger);
  spdlog::set_level(o.quiet ? spdlog::level::warn : spdlog::level::info);

  if (o.print_path) {
    cfg.on_new_pty = [](const std::string& path) {
      std::fprintf(stdout, "%s\n", path.c_str());
      std::fflush(stdout);
    };
  }

  try {
    ncs::kobuki::BaseSimulator sim(cfg);
    g_sim = &sim;
    struct sigaction sa {};
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    for (const int sig : {SIGINT, SIGTERM, SIGHUP}) sigaction(sig, &sa, nullptr);
    std::signal(SIGPIPE, SIG_IGN);

    sim.start();
    serve(sim, o.stdin_control);
    sim.join();
    g_sim = nullptr;
    const auto s = sim.stats();
    spdlog::info("kobuki-sim: exit; {} commands ({} bad), {} feedback packets sent", s.commands, s.bad_commands,
                 s.feedback_sent);
  } catch (const std::exception& e) {
    g_sim = nullptr;
    spdlog::error("{}", e.what());
    return 1;
  }
  return 0;
}
