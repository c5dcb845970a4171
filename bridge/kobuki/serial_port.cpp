#include "bridge/kobuki/serial_port.hpp"

#include <fcntl.h>
#include <poll.h>
#include <termios.h>
#include <unistd.h>
#include <sys/epoll.h>
#include <sys/file.h>
#include <sys/ioctl.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>

#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>
#include <utility>

namespace ncs::kobuki {

namespace {

speed_t baud_constant(unsigned baud) {
  switch (baud) {
    case 9600: return B9600;
    case 19200: return B19200;
    case 38400: return B38400;
    case 57600: return B57600;
    case 115200: return B115200;
    case 230400: return B230400;
    case 460800: return B460800;
    case 921600: return B921600;
    default: return 0;
  }
}

int poll_ms(std::chrono::milliseconds t) {
  if (t.count() <= 0) return 0;
  if (t.count() > 1000000) return 1000000;
  return static_cast<int>(t.count());
}

}  // namespace

SerialPort::~SerialPort() { close(); }

SerialPort::SerialPort(SerialPort&& o) noexcept
    : fd_(std::exchange(o.fd_, -1)),
      ep_(std::exchange(o.ep_, -1)),
      hup_seen_(o.hup_seen_),
      readable_(o.readable_),
      hung_up_(o.hung_up_),
      path_(std::move(o.path_)) {}

SerialPort& SerialPort::operator=(SerialPort&& o) noexcept {
  if (this != &o) {
    close();
    fd_ = std::exchange(o.fd_, -1);
    ep_ = std::exchange(o.ep_, -1);
    hup_seen_ = o.hup_seen_;
    readable_ = o.readable_;
    hung_up_ = o.hung_up_;
    path_ = std::move(o.path_);
  }
  return *this;
}

std::string SerialPort::err(const std::string& what, int errnum) const {
  return "serial " + path_ + ": " + what + ": " + std::strerror(errnum);
}

std::string device_holders(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) return {};
  std::ifstream locks("/proc/locks");
  std::string line, out;
  char want[64];
  std::snprintf(want, sizeof want, "%02x:%02x:%llu", major(st.st_dev), minor(st.st_dev),
                static_cast<unsigned long long>(st.st_ino));
  while (std::getline(locks, line)) {
    // "1: FLOCK  ADVISORY  WRITE 12345 00:19:3 0 EOF" (blocked waiters are marked "->")
    std::istringstream in(line);
    std::string id, type, advisory, mode, pid, dev;
    in >> id >> type;
    if (type == "->") continue;
    in >> advisory >> mode >> pid >> dev;
    if (type != "FLOCK" || dev != want) continue;
    std::string comm;
    std::ifstream c("/proc/" + pid + "/comm");
    std::getline(c, comm);
    out += (out.empty() ? "" : ", ") + std::string("pid ") + pid + (comm.empty() ? "" : " (" + comm + ")");
  }
  return out;
}

void lock_exclusive(int fd, const std::string& path) {
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    const int e = errno;
    if (e == EWOULDBLOCK) {
      const std::string who = device_holders(path);
      throw SerialError(SerialError::Kind::Busy, "serial " + path + ": in use by " +
                                                     (who.empty() ? std::string("another process") : who) +
                                                     " (exclusive lock held); stop that run first");
    }
    throw SerialError(SerialError::Kind::Open, "serial " + path + ": flock failed: " + std::strerror(e));
  }
  if (::ioctl(fd, TIOCEXCL) != 0)
    throw SerialError(SerialError::Kind::Open, "serial " + path + ": TIOCEXCL failed: " + std::strerror(errno));
}

void SerialPort::open(const std::string& path, unsigned baud, bool exclusive) {
  close();
  path_ = path;
  hung_up_ = false;
  const int fd = ::open(path.c_str(), O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (fd < 0) {
    const int e = errno;
    if (e == EBUSY) {  // TIOCEXCL of another process (root is not refused by it; flock below is)
      const std::string who = device_holders(path);
      throw SerialError(SerialError::Kind::Busy, "serial " + path + ": in use by " +
                                                     (who.empty() ? std::string("another process") : who) +
                                                     " (opened exclusively); stop that run first");
    }
    throw SerialError(SerialError::Kind::Open, err("open failed", e));
  }
  take(fd, path, baud, exclusive);
}

void SerialPort::adopt(int fd, const std::string& path, unsigned baud) {
  close();
  path_ = path;
  hung_up_ = false;
  if (::fcntl(fd, F_GETFD) < 0)
    throw SerialError(SerialError::Kind::Open,
                      "serial " + path + ": inherited descriptor " + std::to_string(fd) + " is not open");
  ::fcntl(fd, F_SETFD, FD_CLOEXEC);
  ::fcntl(fd, F_SETFL, ::fcntl(fd, F_GETFL) | O_NONBLOCK);
  take(fd, path, baud, false);
}

void SerialPort::take(int fd, const std::string& path, unsigned baud, bool lock) {
  hup_seen_ = readable_ = false;
  int ep = -1;
  try {
    if (lock) lock_exclusive(fd, path);
    configure(fd, path, baud);
    ep = ::epoll_create1(EPOLL_CLOEXEC);
    epoll_event ev{};
    ev.events = EPOLLIN | EPOLLET;  // not EPOLLOUT: a write-space wake-up would make epoll ask the tty
    ev.data.fd = fd;
    if (ep < 0 || ::epoll_ctl(ep, EPOLL_CTL_ADD, fd, &ev) != 0)
      throw SerialError(SerialError::Kind::Config, err("epoll on the line failed", errno));
  } catch (...) {
    if (ep >= 0) ::close(ep);
    ::close(fd);
    throw;
  }
  fd_ = fd;
  ep_ = ep;
}

void SerialPort::configure(int fd, const std::string& path, unsigned baud) {
  const speed_t speed = baud_constant(baud);
  if (speed == 0)
    throw SerialError(SerialError::Kind::Config, "serial " + path + ": unsupported baud rate " + std::to_string(baud));
  if (!::isatty(fd)) throw SerialError(SerialError::Kind::Config, err("not a terminal device", errno ? errno : ENOTTY));
  termios tio{};
  if (::tcgetattr(fd, &tio) != 0) throw SerialError(SerialError::Kind::Config, err("tcgetattr failed", errno));
  ::cfmakeraw(&tio);  // no echo, no canonical mode, no CR/LF translation, 8 data bits
  tio.c_cflag &= ~static_cast<tcflag_t>(PARENB | CSTOPB | CSIZE | CRTSCTS);
  tio.c_cflag |= CS8 | CLOCAL | CREAD;
  tio.c_iflag &= ~static_cast<tcflag_t>(IXON | IXOFF | IXANY);
  tio.c_cc[VMIN] = 0;
  tio.c_cc[VTIME] = 0;
  if (::cfsetispeed(&tio, speed) != 0 || ::cfsetospeed(&tio, speed) != 0 || ::tcsetattr(fd, TCSANOW, &tio) != 0)
    throw SerialError(SerialError::Kind::Config, err("cannot set raw 8N1 mode", errno));
  ::tcflush(fd, TCIOFLUSH);
}

void SerialPort::close() noexcept {
  if (ep_ >= 0) {
    ::close(ep_);
    ep_ = -1;
  }
  if (fd_ >= 0) {
    ::close(fd_);
    fd_ = -1;
  }
}

void SerialPort::mark_hangup() noexcept {
  hung_up_ = true;
  close();
}

void SerialPort::flush() noexcept {
  if (fd_ >= 0) ::tcflush(fd_, TCIOFLUSH);
}

ReadResult SerialPort::read(std::uint8_t* buf, std::size_t cap, std::chrono::milliseconds timeout) {
  ReadResult r;
  if (fd_ < 0) {
    r.status = hung_up_ ? ReadResult::Status::HangUp : ReadResult::Status::Error;
    r.message = "serial " + path_ + ": port is not open";
    return r;
  }
  if (!readable_ && !hup_seen_) {
    // Bytes that arrive after the last read mark the edge-triggered epoll ready whenever they
    // come, before this wait or during it.
    epoll_event ev{};
    int n;
    do {
      n = ::epoll_wait(ep_, &ev, 1, poll_ms(timeout));
    } while (n < 0 && errno == EINTR);
    if (n < 0) {
      r.status = ReadResult::Status::Error;
      r.message = err("epoll_wait failed", errno);
      return r;
    }
    if (n == 0) return r;  // timeout
    if (ev.events & (EPOLLHUP | EPOLLERR)) hup_seen_ = true;
    if (ev.events & EPOLLIN) readable_ = true;
  }
  if (cap == 0) return r;
  // epoll saw bytes in the line discipline: this read finds them and does not wait for the worker.
  const ssize_t n = ::read(fd_, buf, cap);
  if (n > 0) {
    readable_ = static_cast<std::size_t>(n) == cap;  // a full buffer: there may be more
    r.status = ReadResult::Status::Data;
    r.n = static_cast<std::size_t>(n);
    return r;  // a pending hang-up is reported by a later call
  }
  readable_ = false;
  if (n == 0) {
    if (!hup_seen_) return r;  // raw mode, VMIN 0: no byte (the full buffer held all there was)
    r.status = ReadResult::Status::HangUp;
    r.message = "serial " + path_ + ": hang-up (end of file)";
    mark_hangup();
    return r;
  }
  const int e = errno;
  if (e == EAGAIN || e == EWOULDBLOCK || e == EINTR) return r;
  r.message = err("read failed", e);
  if (e == EIO || e == ENXIO || e == ENODEV) {
    r.status = ReadResult::Status::HangUp;
    mark_hangup();
  } else {
    r.status = ReadResult::Status::Error;
  }
  return r;
}

void SerialPort::write_all(const std::uint8_t* data, std::size_t n, std::chrono::milliseconds timeout) {
  if (fd_ < 0)
    throw SerialError(hung_up_ ? SerialError::Kind::HangUp : SerialError::Kind::NotOpen,
                      "serial " + path_ + ": write on a port that is not open" + (hung_up_ ? " (hung up)" : ""));
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  std::size_t done = 0;
  while (done < n) {
    const ssize_t w = ::write(fd_, data + done, n - done);
    if (w > 0) {
      done += static_cast<std::size_t>(w);
      continue;
    }
    const int e = (w < 0) ? errno : EAGAIN;
    if (e == EINTR) continue;
    if (e == EIO || e == EPIPE || e == ENXIO || e == ENODEV) {
      const std::string msg = err("write failed (hang-up)", e);
      mark_hangup();
      throw SerialError(SerialError::Kind::HangUp, msg);
    }
    if (e != EAGAIN && e != EWOULDBLOCK) throw SerialError(SerialError::Kind::Io, err("write failed", e));
    const auto left =
        std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0)
      throw SerialError(SerialError::Kind::Timeout, "serial " + path_ + ": write timed out after " +
                                                        std::to_string(done) + " of " + std::to_string(n) + " bytes");
    pollfd pfd{fd_, POLLOUT, 0};
    const int pr = ::poll(&pfd, 1, poll_ms(left));
    if (pr < 0 && errno != EINTR) throw SerialError(SerialError::Kind::Io, err("poll failed", errno));
    if (pr > 0 && (pfd.revents & (POLLHUP | POLLERR))) {
      const std::string msg = "serial " + path_ + ": hang-up while writing";
      mark_hangup();
      throw SerialError(SerialError::Kind::HangUp, msg);
    }
  }
}

}  // namespace ncs::kobuki
