# Thin mains: LCM wiring, command line and threads. Output: <build>/retherm-engine, <build>/retherm-plant.
# Everything else of the apps (translators, receivers, the control loop, the
# plant's probe cycle, the source arbiter) is in retherm_apps, which the
# GoogleTests link too.
find_package(CLI11 REQUIRED)
find_package(Threads REQUIRED)

add_library(retherm_app_support INTERFACE)
target_include_directories(retherm_app_support INTERFACE ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(retherm_app_support INTERFACE retherm_core retherm_lcmtypes lcm Threads::Threads)
# lcm-gen's headers are not ours to fix (GCC 12 finds a maybe-uninitialized
# hash in their decode() once inlined): included as system headers, so that
# -Werror applies to the code that uses them, not to them.
target_include_directories(retherm_app_support SYSTEM INTERFACE $<TARGET_PROPERTY:retherm_lcmtypes,BINARY_DIR>)
# lcm-gen's C++ decoders write doubles through int64_t pointers (lcm_coretypes.h),
# which breaks strict aliasing: with -O2, GCC 12 then kept the zero of a
# value-initialised message instead of the decoded drive level. Code that
# decodes LCM messages is compiled without that assumption.
target_compile_options(retherm_app_support INTERFACE -fno-strict-aliasing)

add_library(retherm_apps STATIC
  aom_receiver.cc
  engine_loop.cc
  engine_publisher.cc
  engine_receiver.cc
  lcm_translate.cc
  plant_cycle.cc
  source_arbiter.cc
  telemetry.cc
)
target_link_libraries(retherm_apps PUBLIC retherm_app_support)
retherm_strict_warnings(retherm_apps)

foreach(app engine plant)
  add_executable(retherm-${app} ${app}_main.cc)
  target_link_libraries(retherm-${app} PRIVATE retherm_apps CLI11::CLI11)
  retherm_strict_warnings(retherm-${app})
  set_target_properties(retherm-${app} PROPERTIES
    RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}
    # Exactly the liblcm 1.5.3 of the wheel, never the system's 1.3.1.
    BUILD_RPATH "${RETHERM_LCM_LIBDIR}"
    INSTALL_RPATH "${RETHERM_LCM_LIBDIR}")
endforeach()
target_link_libraries(retherm-engine PRIVATE retherm_config)
