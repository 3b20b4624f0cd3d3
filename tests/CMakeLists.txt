# One ctest runs everything: every tests/cpp/*_test.cc is a GoogleTest
# executable (tests discovered one by one), every tests/python/test_*.py a
# pytest run through the project's interpreter (registered per file, as manif does).
find_package(GTest REQUIRED)
include(GoogleTest)

# Tests of the apps' units (cpp/apps) link retherm_apps, and LCM with it;
# they are left out of a build without the apps.
set(RETHERM_APP_GTESTS engine_loop_test engine_publisher_test engine_receiver_test lcm_translate_test plant_cycle_test
    source_arbiter_test telemetry_test)
# RETHERM_GTEST_ONLY: build and register only these GoogleTests (a list of names; empty: all). The
# ThreadSanitizer build (tools/run_tests.sh, make sanitize) takes the ones whose code runs on more than one
# thread: TSan reports races between threads, and the single-threaded rest would only cost its build.
set(RETHERM_GTEST_ONLY "" CACHE STRING "Only these GoogleTests (names, ;-separated; empty: all)")
file(GLOB RETHERM_GTESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/cpp/*_test.cc)
foreach(src ${RETHERM_GTESTS})
  get_filename_component(name ${src} NAME_WE)
  if(RETHERM_GTEST_ONLY AND NOT name IN_LIST RETHERM_GTEST_ONLY)
    continue()
  endif()
  if(name IN_LIST RETHERM_APP_GTESTS AND NOT TARGET retherm_apps)
    continue()
  endif()
  add_executable(${name} ${src})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR}/cpp/apps)
  target_link_libraries(${name} PRIVATE retherm_core retherm_config GTest::gtest_main GTest::gmock)
  if(name IN_LIST RETHERM_APP_GTESTS)
    target_link_libraries(${name} PRIVATE retherm_apps)
  endif()
  # Files the tests read: the shipped configs and the shared test data (the
  # same files the engine and the pytest suites read).
  target_compile_definitions(${name} PRIVATE
    RETHERM_PAPER_PID_TOML="${PROJECT_SOURCE_DIR}/config/paper_pid.toml"
    RETHERM_LCM_URLS_TXT="${CMAKE_CURRENT_SOURCE_DIR}/data/lcm_urls.txt")
  retherm_strict_warnings(${name})
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 30 PROPERTIES LABELS gtest)
endforeach()

file(GLOB RETHERM_PYTESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/python/test_*.py)
foreach(src ${RETHERM_PYTESTS})
  get_filename_component(name ${src} NAME_WE)
  add_test(NAME pytest.${name}
           COMMAND ${Python_EXECUTABLE} -m pytest -q -p no:cacheprovider ${src}
           WORKING_DIRECTORY ${PROJECT_SOURCE_DIR})
  # Suites that start the engine and the plant over LCM are labelled "lcm"
  # (the sanitizer builds run those and the GoogleTests).
  # They run alone (RUN_SERIAL): beside a CPU-bound suite on 2 cores the
  # SCHED_FIFO engine and the plant starve lcm-logger and the test's own
  # client, which then drop messages (seen: shot results missing from a log).
  set(_labels pytest)
  set(_serial FALSE)
  if(name MATCHES "_lcm$")
    list(APPEND _labels lcm)
    set(_serial TRUE)
  endif()
  # The browser tests (headless Chromium against the engine and plant over LCM) run alone too, but are
  # not rerun by the sanitizer builds (label "browser", not "lcm"): the instrumented engine's side of
  # what they show, the telemetry, is test_telemetry_lcm's.
  if(name MATCHES "_browser$")
    list(APPEND _labels browser)
    set(_serial TRUE)
  endif()
  set_tests_properties(pytest.${name} PROPERTIES
    ENVIRONMENT "RETHERM_BUILD_DIR=${CMAKE_BINARY_DIR};PYTHONPATH=${PROJECT_SOURCE_DIR}/python:${RETHERM_PY_MODULE_DIR}"
    LABELS "${_labels}"
    RUN_SERIAL ${_serial}
    TIMEOUT 600)
endforeach()
# The wheel test runs the README's `pip install .` (an isolated build environment from PyPI, a compile of
# _core and the apps): 348-436 s cold on a busy 2-core VM, so 600 s leaves too little margin beside the
# sanitizer builds of `make test`.
if(TEST pytest.test_wheel_install)
  set_tests_properties(pytest.test_wheel_install PROPERTIES TIMEOUT 1200)
endif()
