// libFuzzer target: arbitrary packets on every channel the engine and the
// plant listen to, through the same decoding (lcm_decode.h), translation
// (lcm_translate.h), probe lock (probe_lock.h) and core entry points as the
// apps' handlers, on a simulated clock with a shot running. Any crash, hang, sanitizer report, non-finite
// command or command above the power limit is a finding.
//
// Input: records of [channel: 1 byte][length: 2 bytes, little endian][payload];
// channel 0 OA sample, 1 shot request, 2 engine command, 3 AOM command (the
// engine's foreign-command check and the plant's laser), 4 engine status,
// 5 advance the clock by payload[0] * 37 us.

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <lcm/lcm-cpp.hpp>
#include <optional>
#include <vector>

#include "lcm_decode.h"
#include "lcm_translate.h"
#include "retherm/aom_command_t.hpp"
#include "retherm/engine/engine.h"
#include "retherm/engine/probe_lock.h"
#include "retherm/engine_command_t.hpp"
#include "retherm/engine_status_t.hpp"
#include "retherm/oa_sample_t.hpp"
#include "retherm/plant/site_plant.h"
#include "retherm/shot_request_t.hpp"

namespace {

using retherm::apps::Decode;
using retherm::apps::OneStringLayout;
using retherm::engine::ProbeLock;
using retherm::engine::ReceivedSample;
using retherm::engine::StepTrigger;
namespace engine = retherm::engine;

// A broken invariant: say which, then abort (libFuzzer keeps the input).
#define Require(ok) RequireAt((ok), #ok, __LINE__)
void RequireAt(bool ok, const char* what, int line) {
  if (!ok) {
    std::fprintf(stderr, "invariant broken at line %d: %s\n", line, what);
    std::abort();
  }
}

struct Harness {
  Harness()
      : config(engine::EngineConfig::Paper()),
        eng(config),
        lock(config.calibration.average_window, 1000000, 400000, 0),
        plant(Site(), retherm::plant::LaserParams{}, retherm::plant::OaProbeParams{}) {
    engine::ShotRequest r;
    r.shot_id = 1;
    r.aim_c = 40.0;
    r.duration_ms = 100.0;
    Require(eng.StartShot(r, 0));
  }
  static retherm::plant::ThermalSiteParams Site() {
    retherm::plant::ThermalSiteParams s;
    s.tau_ms = 20.0;
    s.kappa_c_per_mw = 0.553;
    return s;
  }

  void StepIfDue() {
    StepTrigger t;
    int guard = 0;
    while ((t = lock.Due(now_ns)) != StepTrigger::kNone && guard++ < 8) {
      const int n = lock.Take(t, now_ns, taken.data());
      for (int i = 0; i < n; ++i) eng.PushOaSample(taken[static_cast<size_t>(i)].sample);
      const engine::StepOutput out = eng.Step(now_ns / 1000);
      Require(std::isfinite(out.power_mw) && out.power_mw >= 0.0 && out.power_mw <= config.limits.power_max_mw);
      Require(std::isfinite(out.drive_level) && out.drive_level >= 0.0 && out.drive_level <= 1.0);
      if (out.state != engine::EngineState::kControlling) Require(out.power_mw == 0.0);
    }
  }

  void Packet(std::uint8_t channel, const std::uint8_t* data, std::size_t size) {
    lcm::ReceiveBuffer rb{const_cast<std::uint8_t*>(data), static_cast<std::uint32_t>(size), 0};
    switch (channel % 6) {
      case 0: {
        retherm::oa_sample_t m{};
        if (!Decode(&rb, &m) || !ProbeLock::PlausibleSeq(m.seq)) return;  // as the engine's receiver
        const ReceivedSample r = retherm::apps::ToReceivedSample(m, now_ns);
        (void)ProbeLock::Rings(m.seq, last_seq, config.calibration.average_window);
        last_seq = m.seq;
        lock.Add(r);
        break;
      }
      case 1: {
        retherm::shot_request_t m{};
        if (!Decode(&rb, &m)) return;
        const engine::ShotRequest r = retherm::apps::ToShotRequest(m);
        // As the app: only a request the edge accepts reaches the engine, and
        // the engine, when it starts it, holds the resolved request.
        if (engine::ValidateShotRequest(r, eng.config()).empty() && eng.StartShot(r, now_ns / 1000)) {
          const engine::ShotRequest& held = eng.record().request;
          Require(std::isfinite(held.aim_c) && std::isfinite(held.start_temperature_c) &&
                  held.aim_c < config.limits.temperature_max_c &&
                  held.max_irradiation_ms <= config.limits.irradiation_max_ms);
        }
        break;
      }
      case 2: {
        retherm::engine_command_t m{};
        if (!Decode(&rb, &m)) return;
        const std::optional<retherm::apps::Command> c = retherm::apps::ToCommand(m);
        if (c && c->kind == retherm::apps::Command::kAbort) eng.Abort();
        if (c && c->kind == retherm::apps::Command::kReset) (void)eng.Reset();
        break;
      }
      case 3: {
        retherm::aom_command_t m{};
        if (!Decode(&rb, &m)) return;
        if (m.source_id != 42) eng.ReportForeignCommand();
        plant_us += 10;
        plant.Command(m.drive_level, plant_us);
        (void)plant.Pulse(plant_us);
        Require(std::isfinite(plant.temperature_c()) && plant.power_mw() >= 0.0 && plant.power_mw() <= 150.0);
        break;
      }
      case 4: {
        retherm::engine_status_t m{};
        if (!status_layout.Plausible(data, size)) return;
        if (!Decode(&rb, &m)) return;
        break;
      }
      default:
        now_ns += (size > 0 ? data[0] : 1) * 37000;
        break;
    }
    StepIfDue();
  }

  engine::EngineConfig config;
  engine::Engine eng;
  ProbeLock lock;
  retherm::plant::SitePlant plant;
  std::array<ReceivedSample, ProbeLock::kCapacity> taken{};
  std::int64_t now_ns = 1000000, plant_us = 0, last_seq = -1;
  const OneStringLayout<retherm::engine_status_t, &retherm::engine_status_t::fault_reason> status_layout;
};

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  Harness h;
  std::size_t pos = 0;
  while (pos + 3 <= size) {
    const std::uint8_t channel = data[pos];
    const std::size_t len = std::min<std::size_t>(data[pos + 1] | (data[pos + 2] << 8), size - pos - 3);
    h.Packet(channel, data + pos + 3, len);
    pos += 3 + len;
  }
  // Run the clock on: the backstop and the supervisor must end the shot with the laser off.
  for (int i = 0; i < 40; ++i) {
    h.now_ns += 1000000;
    h.StepIfDue();
  }
  const engine::EngineState st = h.eng.state();
  Require(st != engine::EngineState::kControlling && st != engine::EngineState::kCalibrating);
  return 0;
}
