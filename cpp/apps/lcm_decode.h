#pragma once

// Decoding received LCM messages without trusting the sender. The generated
// C++ decoders return a negative size on most bad input, but throw on some
// (std::length_error for a string whose length field is 0, std::bad_alloc for
// a huge array count), and an exception escaping into LCM's C dispatch ends
// the process. Every handler of the apps therefore subscribes to raw buffers
// and decodes through Decode(): a message that does not decode exactly
// (wrong fingerprint, truncated, oversized, inconsistent lengths) is reported
// as such, for the caller to count and drop. A type with a string is first
// checked against its layout (OneStringLayout), since the decoders take a
// negative string length at face value.

#include <lcm/lcm.h>

#include <cstddef>
#include <cstdint>
#include <exception>
#include <lcm/lcm-cpp.hpp>
#include <string>
#include <vector>

namespace retherm::apps {

/// Where the one string field of a message type lies in its encoding, found
/// by encoding the type itself (so it follows the .lcm file): the generated
/// decoders accept a negative string length (then copy gigabytes from the
/// buffer), so a message with a string is checked against this layout first.
/// For types with exactly one string and otherwise fixed-size fields.
template <typename Message, std::string Message::*Field>
class OneStringLayout {
 public:
  OneStringLayout() {
    Message a{}, b{};
    a.*Field = "";
    b.*Field = "ab";
    const std::vector<std::uint8_t> ea = Encode(a), eb = Encode(b);
    std::size_t i = 0;
    while (i < ea.size() && ea[i] == eb[i]) ++i;
    // The first difference is the low byte of the big-endian int32 length (1 -> 3).
    length_offset_ = i - 3;
    tail_ = ea.size() - length_offset_ - 4 - 1;
  }

  /// Whether `size` bytes at `data` have a string length that fits exactly.
  bool Plausible(const std::uint8_t* data, std::size_t size) const noexcept {
    if (size < length_offset_ + 4 + tail_ + 1) return false;
    const std::uint8_t* p = data + length_offset_;
    const std::int64_t length =
        static_cast<std::int32_t>((static_cast<std::uint32_t>(p[0]) << 24) | (static_cast<std::uint32_t>(p[1]) << 16) |
                                  (static_cast<std::uint32_t>(p[2]) << 8) | p[3]);
    if (length < 1) return false;  // the encoding counts the terminating NUL
    if (static_cast<std::uint64_t>(length) != size - length_offset_ - 4 - tail_) return false;
    return data[length_offset_ + 4 + static_cast<std::size_t>(length) - 1] == 0;
  }

 private:
  static std::vector<std::uint8_t> Encode(const Message& m) {
    std::vector<std::uint8_t> buf(static_cast<std::size_t>(m.getEncodedSize()));
    (void)m.encode(buf.data(), 0, static_cast<int>(buf.size()));
    return buf;
  }
  std::size_t length_offset_ = 0, tail_ = 0;
};

/// Decodes `rbuf` into `msg`; true only if the whole buffer is exactly one
/// valid message of this type. Never throws.
template <typename Message>
[[nodiscard]] bool Decode(const lcm::ReceiveBuffer* rbuf, Message* msg) noexcept {
  if (rbuf == nullptr || rbuf->data == nullptr || rbuf->data_size > 0x7fffffffu) return false;
  try {
    return msg->decode(rbuf->data, 0, static_cast<int>(rbuf->data_size)) == static_cast<int>(rbuf->data_size);
  } catch (const std::exception&) {
    return false;
  } catch (...) {
    return false;
  }
}

/// Subscribes `handler->*Method` to `channel` through LCM's C API: the
/// callback gets the raw buffer and nothing is allocated per message (the C++
/// wrapper builds a std::string of the channel name for every message, and
/// its untyped trampoline was reported by UBSan as called on a null object).
template <typename Handler, void (Handler::*Method)(const lcm::ReceiveBuffer*)>
void SubscribeRaw(lcm::LCM& lcm, const char* channel, Handler* handler) {
  (void)lcm_subscribe(
      lcm.getUnderlyingLCM(), channel,
      [](const lcm_recv_buf_t* rbuf, const char*, void* user) {
        if (rbuf == nullptr || user == nullptr) return;
        const lcm::ReceiveBuffer rb{rbuf->data, rbuf->data_size, rbuf->recv_utime};
        (static_cast<Handler*>(user)->*Method)(&rb);
      },
      handler);
}

}  // namespace retherm::apps
