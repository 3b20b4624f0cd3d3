cmake_minimum_required(VERSION 3.18)

# The version has one source, python/retherm/_version.py (retherm.__version__);
# the wheel's metadata reads the same file (pyproject.toml), the project takes it
# from there, and retherm._core.__version__ is this PROJECT_VERSION.
set(_retherm_version_file "${CMAKE_CURRENT_SOURCE_DIR}/python/retherm/_version.py")
file(STRINGS "${_retherm_version_file}" _retherm_version_line REGEX "^__version__ *=")
if(NOT _retherm_version_line MATCHES "^__version__ *= *\"([0-9]+\\.[0-9]+\\.[0-9]+)\"")
  message(FATAL_ERROR "${_retherm_version_file}: expected a line __version__ = \"X.Y.Z\", found '${_retherm_version_line}'")
endif()
set(_retherm_version "${CMAKE_MATCH_1}")
set_property(DIRECTORY APPEND PROPERTY CMAKE_CONFIGURE_DEPENDS "${_retherm_version_file}")
project(retherm VERSION ${_retherm_version} LANGUAGES C CXX)
if(SKBUILD AND NOT SKBUILD_PROJECT_VERSION VERSION_EQUAL PROJECT_VERSION)
  message(FATAL_ERROR "the wheel's version ${SKBUILD_PROJECT_VERSION} is not ${_retherm_version_file}'s ${PROJECT_VERSION}")
endif()

option(RETHERM_BUILD_APPS "Build the engine and plant executables (need LCM)" ON)
option(RETHERM_BUILD_TESTS "Build the GoogleTest suite and register pytest in ctest" ON)
option(RETHERM_BUILD_PYTHON "Build the pybind11 module retherm._core" ON)
option(RETHERM_BUILD_FUZZ "Build the libFuzzer targets in tests/fuzz (clang)" OFF)
# A wheel (scikit-build-core sets SKBUILD) links the apps with the lcm wheel's
# static liblcm.a: an installed executable must not depend on the site-packages
# it was built against (an isolated build's is deleted afterwards).
if(SKBUILD)
  set(_retherm_lcm_static_default ON)
else()
  set(_retherm_lcm_static_default OFF)
endif()
option(RETHERM_LCM_STATIC "Link the apps with the static liblcm.a of the lcm wheel (no RPATH into site-packages)"
       ${_retherm_lcm_static_default})

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
add_compile_options(-Wall -Wextra -Wpedantic)

# Sanitizer builds (make sanitize): RETHERM_SANITIZE=address,undefined or thread,
# for the core, the apps and the GoogleTests (not the Python module, which would
# need the sanitizer runtime preloaded into the interpreter). The optimisation and
# debug level are the build type's (make sanitize: -O1 -g1, line tables for the
# reports' stack traces, a third of -O2 -g's compile time).
set(RETHERM_SANITIZE "" CACHE STRING "Build with -fsanitize=<this> (e.g. address,undefined or thread)")
if(RETHERM_SANITIZE)
  add_compile_options(-fsanitize=${RETHERM_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=${RETHERM_SANITIZE})
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
# toml++ header-only (TOML_HEADER_ONLY=1, the headers of libtomlplusplus-dev compiled into the one
# translation unit that parses TOML, cpp/src/config_toml.cc): no built artefact (the apps, _core, the
# tests, the wheel) needs libtomlplusplus.so at run time. Debian's CMake config would link the shared
# library (its target defines TOML_HEADER_ONLY=0 TOML_SHARED_LIB=1): only its include directory is taken.
find_package(tomlplusplus 3 REQUIRED)
get_target_property(_retherm_toml_include tomlplusplus::tomlplusplus INTERFACE_INCLUDE_DIRECTORIES)
add_library(retherm_tomlplusplus INTERFACE)
target_include_directories(retherm_tomlplusplus SYSTEM INTERFACE ${_retherm_toml_include})
target_compile_definitions(retherm_tomlplusplus INTERFACE TOML_HEADER_ONLY=1)

# Python: the interpreter of the project's venv (pass -DPython_EXECUTABLE).
if(RETHERM_BUILD_PYTHON OR RETHERM_BUILD_APPS OR RETHERM_BUILD_TESTS)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
endif()

# LCM 1.5.3 from the PyPI wheel in that interpreter's site-packages: its CMake
# config, liblcm and lcm-gen. Binaries get an RPATH to exactly that liblcm,
# so they can never pick up Debian's older liblcm 1.3.1.
if(RETHERM_BUILD_APPS)
  # (again if a cached lcm_DIR is gone, e.g. the isolated environment of an earlier wheel build)
  if(NOT lcm_DIR OR NOT EXISTS "${lcm_DIR}/lcmConfig.cmake")
    execute_process(
      COMMAND "${Python_EXECUTABLE}" -c "import lcm, os; print(os.path.join(os.path.dirname(os.path.dirname(lcm.__file__)), 'lib', 'lcm', 'cmake'))"
      OUTPUT_VARIABLE _lcm_cmake_dir OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _lcm_rc)
    if(NOT _lcm_rc EQUAL 0)
      message(FATAL_ERROR "The Python package lcm==1.5.3 is not installed in ${Python_EXECUTABLE}; run `make setup`.")
    endif()
    set(lcm_DIR "${_lcm_cmake_dir}" CACHE PATH "LCM CMake config directory" FORCE)
  endif()
  find_package(lcm 1.5.3 EXACT REQUIRED CONFIG)
  include(${LCM_USE_FILE})
  get_target_property(_lcm_lib lcm IMPORTED_LOCATION_RELEASE)
  get_filename_component(RETHERM_LCM_LIBDIR "${_lcm_lib}" DIRECTORY)
  if(RETHERM_LCM_STATIC)
    # The apps link the target `lcm` (cpp/apps/CMakeLists.txt): point it at the same
    # wheel's static archive. liblcm.a needs GLib, which the lcm wheel's own
    # tools (lcm-logger ...) also load from the system (libglib2.0-0).
    find_library(RETHERM_GLIB_LIBRARY NAMES glib-2.0 libglib-2.0.so.0 REQUIRED)
    get_target_property(_lcm_lib lcm-static IMPORTED_LOCATION_RELEASE)
    set_target_properties(lcm PROPERTIES
      IMPORTED_LOCATION_RELEASE "${_lcm_lib}"
      INTERFACE_COMPILE_DEFINITIONS LCM_STATIC
      INTERFACE_LINK_LIBRARIES "${RETHERM_GLIB_LIBRARY}")
  endif()
  message(STATUS "LCM ${LCM_VERSION}: ${_lcm_lib}")
endif()

# Python-side build products (retherm._core, generated messages) go here in a
# development build; retherm/__init__.py extends its __path__ to include it.
set(RETHERM_PY_BUILD_DIR ${CMAKE_BINARY_DIR}/python)
# Where the pytest suites find retherm._core: this build's, or (for a build
# without the Python module, e.g. a sanitizer build) another build's.
set(RETHERM_PY_MODULE_DIR ${RETHERM_PY_BUILD_DIR} CACHE PATH "Directory with the built retherm._core for pytest")

add_subdirectory(cpp)
if(RETHERM_BUILD_APPS)
  add_subdirectory(lcmtypes)
  add_subdirectory(cpp/apps)
  if(RETHERM_LCM_STATIC)
    set_target_properties(retherm-engine retherm-plant PROPERTIES INSTALL_RPATH "")
  endif()
endif()
if(RETHERM_BUILD_PYTHON)
  add_subdirectory(cpp/bindings)
endif()

# The wheel (scikit-build-core installs into the wheel's platlib; _core and the
# generated messages are installed by cpp/bindings and lcmtypes): the engine and
# the plant in the package, where retherm.processes.executable finds them
# (retherm/bin); the shipped configs as package data (retherm.configs); the type
# stubs of _core beside it (py.typed ships with the Python sources).
if(SKBUILD)
  if(RETHERM_BUILD_APPS)
    install(TARGETS retherm-engine retherm-plant RUNTIME DESTINATION retherm/bin)
  endif()
  file(GLOB _retherm_configs CONFIGURE_DEPENDS "${PROJECT_SOURCE_DIR}/config/*.toml")
  install(FILES ${_retherm_configs} DESTINATION retherm/configs)
  if(RETHERM_BUILD_PYTHON)
    # pybind11-stubgen imports retherm._core: the sources' package with a copy of
    # the module beside it in a staging directory (retherm/__init__.py extends its
    # __path__ over every retherm/ on sys.path).
    execute_process(COMMAND "${Python_EXECUTABLE}" -c "import pybind11_stubgen"
                    RESULT_VARIABLE _no_stubgen OUTPUT_QUIET ERROR_QUIET)
    if(NOT _no_stubgen EQUAL 0)
      message(FATAL_ERROR "pybind11-stubgen is not installed in ${Python_EXECUTABLE}: the wheel needs the stubs of _core")
    endif()
    set(_stubs "${CMAKE_BINARY_DIR}/stubs")
    set(_retherm_outer_pythonpath "")
    if(DEFINED ENV{PYTHONPATH} AND NOT "$ENV{PYTHONPATH}" STREQUAL "")
      set(_retherm_outer_pythonpath ":$ENV{PYTHONPATH}")
    endif()
    add_custom_command(
      OUTPUT "${_stubs}/retherm/_core.pyi"
      COMMAND "${CMAKE_COMMAND}" -E make_directory "${_stubs}/retherm"
      COMMAND "${CMAKE_COMMAND}" -E copy "$<TARGET_FILE:_core>" "${_stubs}/retherm/"
      # pip's isolated build environment reaches its build requirements (pybind11-stubgen among them) through
      # the PYTHONPATH it sets: kept after ours, or `pip install .` fails with "No module named pybind11_stubgen"
      COMMAND "${CMAKE_COMMAND}" -E env "PYTHONPATH=${PROJECT_SOURCE_DIR}/python:${_stubs}${_retherm_outer_pythonpath}"
              "${Python_EXECUTABLE}" -m pybind11_stubgen retherm._core -o "${_stubs}" --exit-code
      DEPENDS _core
      COMMENT "Type stubs for retherm._core (wheel)"
      VERBATIM)
    add_custom_target(retherm_core_stubs ALL DEPENDS "${_stubs}/retherm/_core.pyi")
    install(FILES "${_stubs}/retherm/_core.pyi" DESTINATION retherm)
  endif()
endif()
if(RETHERM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(RETHERM_BUILD_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
