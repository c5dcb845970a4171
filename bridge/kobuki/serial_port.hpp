// Minimal POSIX serial port for the Kobuki link: raw 8N1 at 115200 (termios), non-blocking reads
// bounded by an edge-triggered epoll, write-all with a deadline, hang-up
// detection (EPOLLHUP / read()==0 / EIO).
// Why not poll() and read-until-EAGAIN: on Linux both, when the line discipline holds no byte,
// wait (uninterruptibly, no timeout) for the kernel worker that moves received bytes into it
// (n_tty_poll and n_tty_read call tty_buffer_flush_work), and TIOCINQ waits for the lock that
// worker holds while it moves them. That worker runs at normal scheduling: on a busy machine a
// SCHED_FIFO reader then waits for it, for 150 ms and more. An edge-triggered epoll asks the tty
// only once bytes arrived, and a read after it finds them, so the reader waits only in epoll_wait,
// bounded by its timeout (docs/TOPICS.md, "The bridge under load").
// Works with USB-serial adapters (/dev/ttyUSB*, /dev/kobuki) and pseudo-terminal slaves.
// Not thread-safe: use one SerialPort from one thread.
#pragma once

#include <chrono>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>

namespace ncs::kobuki {

class SerialError : public std::runtime_error {
 public:
  enum class Kind { Open, Busy, Config, Io, HangUp, Timeout, NotOpen };
  SerialError(Kind kind, const std::string& what) : std::runtime_error(what), kind_(kind) {}
  Kind kind() const { return kind_; }
  bool hangup() const { return kind_ == Kind::HangUp; }

 private:
  Kind kind_;
};

struct ReadResult {
  enum class Status {
    Data,     // n > 0 bytes were read
    Timeout,  // nothing arrived within the timeout
    HangUp,   // the other end went away (USB unplugged, pty master closed); port is now closed
    Error     // other I/O error, see message; port stays open
  };
  Status status = Status::Timeout;
  std::size_t n = 0;
  std::string message;  // "<path>: <strerror>" for HangUp/Error
  explicit operator bool() const { return status == Status::Data; }
};

// "pid 123 (ncs-bridge-guard)" for each process holding a flock on the device, "" if none.
std::string device_holders(const std::string& path);
// flock(LOCK_EX|LOCK_NB) and TIOCEXCL on an open tty; throws SerialError Kind::Busy naming the holder.
void lock_exclusive(int fd, const std::string& path);

class SerialPort {
 public:
  SerialPort() = default;
  ~SerialPort();
  SerialPort(const SerialPort&) = delete;
  SerialPort& operator=(const SerialPort&) = delete;
  SerialPort(SerialPort&& o) noexcept;
  SerialPort& operator=(SerialPort&& o) noexcept;

  // Opens `path` O_RDWR|O_NOCTTY|O_NONBLOCK, sets raw 8N1 at `baud`, no flow control, and
  // discards stale input. Throws SerialError (Kind::Open / Kind::Config) with the path and errno
  // text, e.g. "serial /dev/kobuki: open failed: No such file or directory".
  // With `exclusive` (the default) the device is also taken exclusively: flock(LOCK_EX|LOCK_NB) on
  // it and TIOCEXCL; a device another process holds throws Kind::Busy naming the holder's pid.
  void open(const std::string& path, unsigned baud = 115200, bool exclusive = true);
  // Takes over an open descriptor (inherited from ncs-bridge-guard, which holds the lock) and
  // configures it like open(); it becomes close-on-exec and non-blocking.
  void adopt(int fd, const std::string& path, unsigned baud = 115200);
  void close() noexcept;
  bool is_open() const { return fd_ >= 0; }
  // True once a hang-up was detected (the port is closed at that point); cleared by open().
  bool hung_up() const { return hung_up_; }
  const std::string& path() const { return path_; }
  int fd() const { return fd_; }

  // Waits up to `timeout` for input, then reads at most `cap` bytes of what arrived. Never throws,
  // never waits for the kernel's tty worker (see the top of this file).
  ReadResult read(std::uint8_t* buf, std::size_t cap, std::chrono::milliseconds timeout);

  // Writes all bytes, waiting (poll POLLOUT) up to `timeout` in total. Throws SerialError:
  // Kind::HangUp on EIO/EPIPE/POLLHUP (port closed), Kind::Timeout, Kind::Io, Kind::NotOpen.
  void write_all(const std::uint8_t* data, std::size_t n,
                 std::chrono::milliseconds timeout = std::chrono::milliseconds(100));

  // Discards unread input and unsent output (tcflush TCIOFLUSH).
  void flush() noexcept;

 private:
  // Locks (if asked) and configures the line, then owns fd; closes it and rethrows on failure.
  void take(int fd, const std::string& path, unsigned baud, bool lock);
  void configure(int fd, const std::string& path, unsigned baud);
  std::string err(const std::string& what, int errnum) const;
  void mark_hangup() noexcept;
  int fd_ = -1;
  int ep_ = -1;            // epoll on fd_ (EPOLLIN, edge-triggered)
  bool hup_seen_ = false;  // epoll reported EPOLLHUP/EPOLLERR (once: edge-triggered); reported when the input is read
  bool readable_ = false;  // epoll reported bytes that no read has taken yet
  bool hung_up_ = false;
  std::string path_;
};

}  // namespace ncs::kobuki
