# libFuzzer targets (clang only): configured by `make fuzz` in build-fuzz with
# CXX=clang++ and RETHERM_SANITIZE=fuzzer-no-link,address,undefined, so the
# core is instrumented for coverage and checked by the sanitizers.
foreach(target fuzz_engine_messages fuzz_config)
  add_executable(${target} ${target}.cc)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()
target_include_directories(fuzz_engine_messages PRIVATE ${PROJECT_SOURCE_DIR}/cpp/apps)
# The apps' message translation itself (lcm_translate.cc), instrumented with the rest.
target_sources(fuzz_engine_messages PRIVATE ${PROJECT_SOURCE_DIR}/cpp/apps/lcm_translate.cc)
target_link_libraries(fuzz_engine_messages PRIVATE retherm_core retherm_lcmtypes lcm)
target_compile_options(fuzz_engine_messages PRIVATE -fno-strict-aliasing)
target_link_libraries(fuzz_config PRIVATE retherm_core retherm_config)
