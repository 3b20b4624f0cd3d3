cmake_minimum_required(VERSION 3.18)
project(retherm VERSION 0.1.0 LANGUAGES C CXX)

option(RETHERM_BUILD_APPS "Build the engine and plant executables (need LCM)" ON)
option(RETHERM_BUILD_TESTS "Build the GoogleTest suite and register pytest in ctest" ON)
option(RETHERM_BUILD_PYTHON "Build the pybind11 module retherm._core" ON)
option(RETHERM_BUILD_FUZZ "Build the libFuzzer targets in tests/fuzz (clang)" OFF)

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
# need the sanitizer runtime preloaded into the interpreter).
set(RETHERM_SANITIZE "" CACHE STRING "Build with -fsanitize=<this> (e.g. address,undefined or thread)")
if(RETHERM_SANITIZE)
  add_compile_options(-fsanitize=${RETHERM_SANITIZE} -fno-omit-frame-pointer -fno-sanitize-recover=all -g)
  add_link_options(-fsanitize=${RETHERM_SANITIZE})
endif()

find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(tomlplusplus REQUIRED)

# Python: the interpreter of the project's venv (pass -DPython_EXECUTABLE).
if(RETHERM_BUILD_PYTHON OR RETHERM_BUILD_APPS OR RETHERM_BUILD_TESTS)
  find_package(Python 3.9 REQUIRED COMPONENTS Interpreter Development.Module)
endif()

# LCM 1.5.3 from the PyPI wheel in that interpreter's site-packages: its CMake
# config, liblcm and lcm-gen. Binaries get an RPATH to exactly that liblcm,
# so they can never pick up Debian's older liblcm 1.3.1.
if(RETHERM_BUILD_APPS)
  if(NOT lcm_DIR)
    execute_process(
      COMMAND "${Python_EXECUTABLE}" -c "import lcm, os; print(os.path.join(os.path.dirname(os.path.dirname(lcm.__file__)), 'lib', 'lcm', 'cmake'))"
      OUTPUT_VARIABLE _lcm_cmake_dir OUTPUT_STRIP_TRAILING_WHITESPACE RESULT_VARIABLE _lcm_rc)
    if(NOT _lcm_rc EQUAL 0)
      message(FATAL_ERROR "The Python package lcm==1.5.3 is not installed in ${Python_EXECUTABLE}; run `make setup`.")
    endif()
    set(lcm_DIR "${_lcm_cmake_dir}" CACHE PATH "LCM CMake config directory")
  endif()
  find_package(lcm 1.5.3 EXACT REQUIRED CONFIG)
  include(${LCM_USE_FILE})
  get_target_property(_lcm_lib lcm IMPORTED_LOCATION_RELEASE)
  get_filename_component(RETHERM_LCM_LIBDIR "${_lcm_lib}" DIRECTORY)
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
endif()
if(RETHERM_BUILD_PYTHON)
  add_subdirectory(cpp/bindings)
endif()
if(RETHERM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(RETHERM_BUILD_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
