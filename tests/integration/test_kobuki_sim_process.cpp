// The ncs-kobuki-sim executable as a child process (moved from tests/unit, which is pure
// in-process code): --print-path, --link, --log, --control FIFO, fault injection, SIGTERM.
// NCS_KOBUKI_SIM_EXE is the executable's path, defined by tests/integration/CMakeLists.txt.
#include <gtest/gtest.h>

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <ctime>
#include <fstream>
#include <optional>
#include <set>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include "bridge/kobuki/kobuki_base.hpp"
#include "bridge/kobuki/kobuki_protocol.hpp"
#include "tests/kobuki_test_util.hpp"

#ifndef NCS_KOBUKI_SIM_EXE
#error "NCS_KOBUKI_SIM_EXE: the path of ncs-kobuki-sim, defined by the build"
#endif

using namespace ncs::kobuki;
using namespace std::chrono_literals;
using Clock = std::chrono::steady_clock;

namespace {

using ncs::kobuki::testing::collect;

std::int64_t mono_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::int64_t>(ts.tv_sec) * 1000000000LL + ts.tv_nsec;
}

}  // namespace

TEST(KobukiSimProcess, CommandLineLinkLogFifoAndCleanExit) {
  const std::string exe = NCS_KOBUKI_SIM_EXE;
  ASSERT_EQ(::access(exe.c_str(), X_OK), 0) << exe << " not built";
  char tmpl[] = "/tmp/kobuki_sim_test.XXXXXX";
  ASSERT_NE(::mkdtemp(tmpl), nullptr);
  const std::string dir = tmpl;
  const std::string link = dir + "/kobuki0", log = dir + "/cmd.csv", ctl = dir + "/sim.ctl";

  int out[2];
  ASSERT_EQ(::pipe(out), 0);
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::dup2(out[1], STDOUT_FILENO);
    ::close(out[0]);
    ::close(out[1]);
    ::execl(exe.c_str(), exe.c_str(), "--link", link.c_str(), "--print-path", "--log", log.c_str(), "--control",
            ctl.c_str(), "--initial-encoder", "65000,500", "--quiet", static_cast<char*>(nullptr));
    std::_Exit(127);
  }
  ::close(out[1]);
  // First stdout line: the slave path.
  std::string line;
  const auto end = Clock::now() + 5s;
  while (line.find('\n') == std::string::npos && Clock::now() < end) {
    pollfd p{out[0], POLLIN, 0};
    if (::poll(&p, 1, 100) > 0) {
      char b[256];
      const ssize_t n = ::read(out[0], b, sizeof b);
      if (n <= 0) break;
      line.append(b, static_cast<std::size_t>(n));
    }
  }
  ASSERT_NE(line.find('\n'), std::string::npos) << "no path printed";
  const std::string path = line.substr(0, line.find('\n'));
  EXPECT_EQ(path.rfind("/dev/pts/", 0), 0u) << path;
  char target[256] = {0};
  ASSERT_GT(::readlink(link.c_str(), target, sizeof target - 1), 0);
  EXPECT_EQ(std::string(target), path);
  struct stat st {};
  ASSERT_EQ(::stat(ctl.c_str(), &st), 0);
  EXPECT_TRUE(S_ISFIFO(st.st_mode));

  const std::int64_t t_start = mono_ns();
  {
    KobukiBase base;
    base.open(link, 3000ms);
    EXPECT_EQ(base.latest()->left_encoder, 65000);
    EXPECT_EQ(base.latest()->right_encoder, 500);
    collect(base, 5, 3000ms, 0.1);
    collect(base, 5, 3000ms, 0.25);
    ASSERT_TRUE(base.stop());
    // Fault injection through the FIFO.
    const int fd = ::open(ctl.c_str(), O_WRONLY | O_NONBLOCK);
    ASSERT_GE(fd, 0);
    const char msg[] = "bump 0.4\n";
    ASSERT_EQ(::write(fd, msg, sizeof msg - 1), static_cast<ssize_t>(sizeof msg - 1));
    ::close(fd);
    bool bumped = false;
    const auto bend = Clock::now() + 3s;
    while (!bumped && Clock::now() < bend) bumped = base.poll(50ms).bumper != 0;
    EXPECT_TRUE(bumped);
    base.stop();
  }

  ASSERT_EQ(::kill(pid, SIGTERM), 0);
  int status = 0;
  pid_t w = 0;
  const auto wend = Clock::now() + 5s;
  while ((w = ::waitpid(pid, &status, WNOHANG)) == 0 && Clock::now() < wend) std::this_thread::sleep_for(10ms);
  if (w == 0) {
    ::kill(pid, SIGKILL);
    ::waitpid(pid, &status, 0);
    FAIL() << "simulator did not exit on SIGTERM";
  }
  const std::int64_t t_exit = mono_ns();
  ::close(out[0]);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << "status " << status;
  EXPECT_NE(::access(link.c_str(), F_OK), 0) << "symlink not removed";
  EXPECT_NE(::access(ctl.c_str(), F_OK), 0) << "FIFO not removed";

  // The command log: header, then one row per BaseControl with a CLOCK_MONOTONIC stamp.
  std::ifstream csv(log);
  std::string header;
  ASSERT_TRUE(std::getline(csv, header));
  EXPECT_EQ(header, "mono_ns,speed_mm_s,radius_mm");
  std::set<int> speeds;
  std::int64_t prev = 0;
  std::size_t rows = 0;
  for (std::string row; std::getline(csv, row);) {
    std::istringstream rs(row);
    std::string a, b, c;
    ASSERT_TRUE(std::getline(rs, a, ',') && std::getline(rs, b, ',') && std::getline(rs, c)) << row;
    const std::int64_t t = std::stoll(a);
    EXPECT_GE(t, t_start);
    EXPECT_LE(t, t_exit) << row;  // logged on reception, which may trail the write a little
    EXPECT_GE(t, prev);
    prev = t;
    speeds.insert(std::stoi(b));
    EXPECT_EQ(std::stoi(c), 0);
    ++rows;
  }
  EXPECT_GE(rows, 10u);
  EXPECT_TRUE(speeds.count(100) && speeds.count(250) && speeds.count(0));
  ::unlink(log.c_str());
  ::rmdir(dir.c_str());
}
