#pragma once

// A bounded single-producer single-consumer queue: one thread pushes, one
// other thread pops; no locks, no allocation after construction. Push fails
// (returns false) when full.
//
// Items are copied in and out by Push() and Pop(), or built and read in
// place in their slot (BeginPush()/CommitPush(), Front()/PopFront()) for
// items too large to copy, or holding storage reserved once (InitSlots())
// that a copy would reallocate. The engine uses it for OA samples and
// operator commands (receive -> control thread), and for results and status
// (control -> publisher thread); the plant for AOM commands.

#include <array>
#include <atomic>
#include <cstddef>

namespace retherm::apps {

template <typename T, std::size_t Capacity>
class SpscQueue {
  static_assert(Capacity > 0 && (Capacity & (Capacity - 1)) == 0, "Capacity must be a power of two");

 public:
  static constexpr std::size_t kCapacity = Capacity;

  /// Calls `init(T&)` on every slot, e.g. to reserve a vector's capacity once.
  /// Only before either thread uses the queue.
  template <typename Init>
  void InitSlots(Init init) {
    for (T& slot : buffer_) init(slot);
  }

  // Producer side.

  /// Copies `value` in; false (and nothing stored) when full.
  bool Push(const T& value) noexcept {
    T* slot = BeginPush();
    if (slot == nullptr) return false;
    *slot = value;
    CommitPush();
    return true;
  }

  /// The next free slot to fill in place, or nullptr when full. The item is
  /// not visible to the consumer until CommitPush(); the slot holds whatever
  /// its last item left there.
  T* BeginPush() noexcept {
    const std::size_t head = head_.load(std::memory_order_relaxed);
    if (head - tail_.load(std::memory_order_acquire) == Capacity) return nullptr;
    return &buffer_[head & (Capacity - 1)];
  }

  /// Publishes the slot of the last successful BeginPush().
  void CommitPush() noexcept { head_.store(head_.load(std::memory_order_relaxed) + 1, std::memory_order_release); }

  /// Free slots as the producer sees them (the consumer may free more meanwhile).
  std::size_t FreeSlots() const noexcept {
    return Capacity - (head_.load(std::memory_order_relaxed) - tail_.load(std::memory_order_acquire));
  }

  // Consumer side.

  /// Copies the oldest item out; false (and `*value` untouched) when empty.
  bool Pop(T* value) noexcept {
    const T* front = Front();
    if (front == nullptr) return false;
    *value = *front;
    PopFront();
    return true;
  }

  /// The oldest item, read in place, or nullptr when empty. It stays valid
  /// until PopFront().
  T* Front() noexcept {
    const std::size_t tail = tail_.load(std::memory_order_relaxed);
    if (tail == head_.load(std::memory_order_acquire)) return nullptr;
    return &buffer_[tail & (Capacity - 1)];
  }

  /// Frees the slot of the last non-null Front() for the producer.
  void PopFront() noexcept { tail_.store(tail_.load(std::memory_order_relaxed) + 1, std::memory_order_release); }

 private:
  std::array<T, Capacity> buffer_{};
  alignas(64) std::atomic<std::size_t> head_{0};  // written by the producer only
  alignas(64) std::atomic<std::size_t> tail_{0};  // written by the consumer only
};

}  // namespace retherm::apps
