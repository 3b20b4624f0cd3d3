# Warnings are errors in the project's own code: the core, the config
# reader, the apps, the bindings and the GoogleTests (the top-level
# CMakeLists.txt turns on -Wall -Wextra -Wpedantic for everything). Not for
# third-party code (imported targets' headers are system headers) nor
# lcm-gen's generated code. RETHERM_WARNINGS_AS_ERRORS=OFF to build with a
# compiler that warns about something new.
option(RETHERM_WARNINGS_AS_ERRORS "Treat compiler warnings in retherm's own code as errors" ON)
function(retherm_strict_warnings target)
  if(RETHERM_WARNINGS_AS_ERRORS)
    target_compile_options(${target} PRIVATE -Werror)
    # GCC 12's -Wmaybe-uninitialized fires inside libstdc++ (std::function in
    # <regex>) when the sanitizers are on (make sanitize): a known false
    # positive of the analysis, kept a warning, not an error.
    if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
      target_compile_options(${target} PRIVATE -Wno-error=maybe-uninitialized)
    endif()
  endif()
endfunction()

# The core: control, OA measurement, plant model, engine state machine and the
# simulated-time shot driver. It knows nothing of LCM, threads or files.
add_library(retherm_core STATIC
  src/aom_curve.cc
  src/dead_time.cc
  src/discrete_filter.cc
  src/engine.cc
  src/engine_config.cc
  src/engine_state.cc
  src/grueneisen.cc
  src/heated_site.cc
  src/interlock.cc
  src/thermal_dose.cc
  src/laser.cc
  src/model_based.cc
  src/oa_averager.cc
  src/oa_calibration.cc
  src/oa_probe.cc
  src/pid.cc
  src/shot.cc
  src/site_plant.cc
  src/shot_simulation.cc
  src/supervisor.cc
  src/thermal_site.cc
)
target_include_directories(retherm_core PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include
                                        PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(retherm_core PUBLIC Eigen3::Eigen)
retherm_strict_warnings(retherm_core)

# The TOML config reader (files and parsing live outside the core).
add_library(retherm_config STATIC src/config_toml.cc)
target_include_directories(retherm_config PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(retherm_config PUBLIC retherm_core PRIVATE retherm_tomlplusplus)  # header-only (top-level CMakeLists.txt)
retherm_strict_warnings(retherm_config)
