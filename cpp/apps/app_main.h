#pragma once

// The command-line edges both processes share: parsing with the project's
// exit codes, and main() turning an escaped exception into status 1.

#include <CLI/CLI.hpp>
#include <cstdio>
#include <exception>
#include <optional>

namespace retherm::apps {

/// Parses the command line; an exit code when the program should stop here
/// (0 after --help, 2 on bad usage), nothing when it should go on.
inline std::optional<int> ParseCommandLine(CLI::App& app, int argc, char** argv) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    return app.exit(e) == 0 ? 0 : 2;
  }
  return std::nullopt;
}

/// `run(argc, argv)`, with any exception reported as "<program>: <what>" and exit status 1.
template <typename Run>
int GuardedMain(const char* program, Run run, int argc, char** argv) {
  try {
    return run(argc, argv);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s: %s\n", program, e.what());
    return 1;
  }
}

}  // namespace retherm::apps
