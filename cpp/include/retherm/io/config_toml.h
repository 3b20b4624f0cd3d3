#pragma once

#include <string>
#include <string_view>

#include "retherm/engine/engine_config.h"

namespace retherm::io {

/// Parses an engine config from TOML text and validates it.
///
/// Every field of [controller], [pid], [prefilter], [limits], [calibration],
/// [aom] and [supervisor] is required (pid.tt_s only for back_calculation);
/// unknown sections or keys are errors (they are usually typos); [provenance]
/// is free-form and kept as text. Throws std::invalid_argument with a message
/// that names `source`, the field, its value and the allowed range.
engine::EngineConfig ParseEngineConfig(std::string_view toml_text, const std::string& source = "<string>");

/// Reads and parses a config file (throws std::invalid_argument, naming the
/// file, when it cannot be read or is invalid).
engine::EngineConfig LoadEngineConfigFile(const std::string& path);

/// The config as TOML that ParseEngineConfig() reads back to an equal config.
std::string ToToml(const engine::EngineConfig& config);

/// A human-readable listing of the config with units (for --check).
std::string Describe(const engine::EngineConfig& config);

}  // namespace retherm::io
