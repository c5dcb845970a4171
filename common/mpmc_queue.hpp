// A bounded lock-free multi-producer multi-consumer queue (D. Vyukov's bounded MPMC queue: one
// sequence number per cell, producers and consumers each claim a position with one CAS). The
// real-time units push the row of every published sample from their control path without a lock
// or a system call; a low-priority writer thread pops and writes them (common/dds_record_tap.*).
// push() never blocks: a full queue refuses the element (the caller counts the loss).
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <stdexcept>

namespace ncs {

template <typename T>
class MpmcQueue {
 public:
  // capacity: a power of two >= 2.
  explicit MpmcQueue(std::size_t capacity) : mask_(capacity - 1), cells_(new Cell[capacity]) {
    if (capacity < 2 || (capacity & (capacity - 1)) != 0)
      throw std::invalid_argument("MpmcQueue: the capacity must be a power of two >= 2");
    for (std::size_t i = 0; i < capacity; ++i) cells_[i].seq.store(i, std::memory_order_relaxed);
  }
  MpmcQueue(const MpmcQueue&) = delete;
  MpmcQueue& operator=(const MpmcQueue&) = delete;

  // False when the queue is full (v is left untouched).
  bool push(T&& v) {
    std::size_t pos = tail_.load(std::memory_order_relaxed);
    Cell* c = nullptr;
    for (;;) {
      c = &cells_[pos & mask_];
      const std::size_t seq = c->seq.load(std::memory_order_acquire);
      const auto dif = static_cast<std::intptr_t>(seq) - static_cast<std::intptr_t>(pos);
      if (dif == 0) {
        if (tail_.compare_exchange_weak(pos, pos + 1, std::memory_order_relaxed)) break;
      } else if (dif < 0) {
        return false;  // full: the cell still holds an element a lap behind
      } else {
        pos = tail_.load(std::memory_order_relaxed);
      }
    }
    c->value = std::move(v);
    c->seq.store(pos + 1, std::memory_order_release);
    return true;
  }

  // False when the queue is empty.
  bool pop(T& out) {
    std::size_t pos = head_.load(std::memory_order_relaxed);
    Cell* c = nullptr;
    for (;;) {
      c = &cells_[pos & mask_];
      const std::size_t seq = c->seq.load(std::memory_order_acquire);
      const auto dif = static_cast<std::intptr_t>(seq) - static_cast<std::intptr_t>(pos + 1);
      if (dif == 0) {
        if (head_.compare_exchange_weak(pos, pos + 1, std::memory_order_relaxed)) break;
      } else if (dif < 0) {
        return false;  // empty
      } else {
        pos = head_.load(std::memory_order_relaxed);
      }
    }
    out = std::move(c->value);
    c->seq.store(pos + mask_ + 1, std::memory_order_release);
    return true;
  }

  std::size_t capacity() const { return mask_ + 1; }

 private:
  struct Cell {
    std::atomic<std::size_t> seq{0};
    T value{};
  };
  const std::size_t mask_;
  std::unique_ptr<Cell[]> cells_;
  alignas(64) std::atomic<std::size_t> tail_{0};
  alignas(64) std::atomic<std::size_t> head_{0};
};

}  // namespace ncs
