#include "retherm/engine/interlock.h"

#include <cmath>
#include <cstdio>

namespace retherm::engine {

namespace {
constexpr EnumName<Readiness> kReadinessNames[] = {
    {Readiness::kStandby, "STANDBY"},
    {Readiness::kReady, "READY"},
};
}  // namespace

const char* ToString(Readiness readiness) { return NameOf(kReadinessNames, readiness); }

void Interlock::Update(const InterlockReading& reading, std::int64_t receipt_us) noexcept {
  if (have_ && reading.seq <= last_.seq) {  // a duplicate, a reordered one, or another bridge
    ++ignored_;
    return;
  }
  const std::int64_t timeout_us = static_cast<std::int64_t>(std::llround(config_.timeout_ms * 1e3));
  // Unknown meanwhile (or a clock that went back: a simulation's next run): the arming starts again.
  const bool gap = have_ && (receipt_us - last_receipt_us_ > timeout_us || receipt_us < last_receipt_us_);
  if (!reading.key_on) {
    key_armed_from_ = false;
  } else if (!key_armed_from_ || gap) {
    key_armed_from_ = true;
    key_on_since_us_ = receipt_us;
  }
  last_ = reading;
  last_receipt_us_ = receipt_us;
  have_ = true;
}

InterlockView Interlock::View(std::int64_t now_us) const noexcept {
  InterlockView v;
  v.required = config_.required;
  v.ignored = ignored_;
  if (!have_) return v;
  v.received = true;
  v.age_ms = static_cast<double>(now_us - last_receipt_us_) * 1e-3;
  v.fresh = v.age_ms <= config_.timeout_ms;
  v.key_on = last_.key_on;
  v.estop_released = last_.estop_released;
  v.foot_switch = last_.foot_switch;
  v.armed = v.fresh && last_.key_on && key_armed_from_ &&
            static_cast<double>(now_us - key_on_since_us_) * 1e-3 >= config_.arming_delay_ms;
  v.readiness = v.armed && v.estop_released ? Readiness::kReady : Readiness::kStandby;
  return v;
}

std::int64_t Interlock::stale_at_us() const noexcept {
  if (!have_) return -1;
  return last_receipt_us_ + static_cast<std::int64_t>(std::llround(config_.timeout_ms * 1e3));
}

bool Interlock::PermitsStart(std::int64_t now_us, char* why, std::size_t size) const noexcept {
  if (size > 0) why[0] = '\0';
  if (!config_.required) return true;
  const InterlockView v = View(now_us);
  if (!v.received) {
    std::snprintf(why, size, "interlock: no interlock message received (RETHERM_INTERLOCK; interlock.required)");
    return false;
  }
  if (!v.fresh) {
    std::snprintf(why, size, "interlock: the latest interlock message is %.1f ms old (interlock.timeout_ms = %g)",
                  v.age_ms, config_.timeout_ms);
    return false;
  }
  if (!v.estop_released) {
    std::snprintf(why, size, "interlock: the emergency stop is pressed");
    return false;
  }
  if (!v.key_on) {
    std::snprintf(why, size, "interlock: the key switch is off (STANDBY)");
    return false;
  }
  if (!v.armed) {
    std::snprintf(why, size, "interlock: the key is not armed yet (STANDBY: on for %.0f ms, arming_delay_ms = %g)",
                  static_cast<double>(now_us - key_on_since_us_) * 1e-3, config_.arming_delay_ms);
    return false;
  }
  if (!v.foot_switch) {
    std::snprintf(why, size, "interlock: the foot switch is not pressed");
    return false;
  }
  return true;
}

InterlockVerdict Interlock::Judge(std::int64_t now_us, char* why, std::size_t size) const noexcept {
  if (size > 0) why[0] = '\0';
  if (!config_.required) return InterlockVerdict::kEmit;
  const InterlockView v = View(now_us);
  if (!v.fresh) {
    if (v.received) {
      std::snprintf(why, size, "interlock: no interlock message for %.3f ms (interlock.timeout_ms = %g)", v.age_ms,
                    config_.timeout_ms);
    } else {
      std::snprintf(why, size, "interlock: no interlock message received");
    }
    return InterlockVerdict::kFault;
  }
  if (!v.estop_released) {
    std::snprintf(why, size, "interlock: emergency stop pressed");
    return InterlockVerdict::kFault;
  }
  if (!v.key_on) {
    std::snprintf(why, size, "interlock: key switch turned off");
    return InterlockVerdict::kStop;
  }
  if (!v.foot_switch) {
    std::snprintf(why, size, "interlock: foot switch released");
    return InterlockVerdict::kStop;
  }
  return InterlockVerdict::kEmit;
}

}  // namespace retherm::engine
