# libFuzzer targets (clang only), built with RETHERM_BUILD_FUZZ=ON in the ASan + UBSan tree of
# `make sanitize` (CXX=clang++, RETHERM_SANITIZE=address,undefined): the code they reach (the core, the
# config reader, the message translation) is instrumented for coverage (-fsanitize=fuzzer-no-link; the
# GoogleTests and the apps of the same tree link it and never call the fuzzer), and checked by the sanitizers.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "RETHERM_BUILD_FUZZ needs clang (libFuzzer): configure with CXX=clang++")
endif()
foreach(lib retherm_core retherm_config)
  target_compile_options(${lib} PRIVATE -fsanitize=fuzzer-no-link)
endforeach()
foreach(target fuzz_engine_messages fuzz_config)
  add_executable(${target} ${target}.cc)
  target_compile_options(${target} PRIVATE -fsanitize=fuzzer-no-link)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
endforeach()
target_include_directories(fuzz_engine_messages PRIVATE ${PROJECT_SOURCE_DIR}/cpp/apps)
# The apps' message translation itself (lcm_translate.cc), instrumented with the rest.
target_sources(fuzz_engine_messages PRIVATE ${PROJECT_SOURCE_DIR}/cpp/apps/lcm_translate.cc)
target_link_libraries(fuzz_engine_messages PRIVATE retherm_core retherm_lcmtypes lcm)
target_compile_options(fuzz_engine_messages PRIVATE -fno-strict-aliasing)
target_link_libraries(fuzz_config PRIVATE retherm_core retherm_config)
