# retherm._core: the same core the engine links, for tests and fast simulation
# (layout of pybind/scikit_build_example).
if(NOT pybind11_DIR)
  execute_process(COMMAND "${Python_EXECUTABLE}" -m pybind11 --cmakedir
                  OUTPUT_VARIABLE pybind11_DIR OUTPUT_STRIP_TRAILING_WHITESPACE)
endif()
find_package(pybind11 CONFIG REQUIRED)

python_add_library(_core MODULE
  module.cc control_py.cc oa_py.cc plant_py.cc engine_py.cc sim_py.cc config_py.cc
  WITH_SOABI)
target_link_libraries(_core PRIVATE pybind11::headers retherm_core retherm_config)
target_compile_definitions(_core PRIVATE RETHERM_VERSION="${PROJECT_VERSION}")
retherm_strict_warnings(_core)
if(SKBUILD)
  install(TARGETS _core DESTINATION retherm)
else()
  set_target_properties(_core PROPERTIES LIBRARY_OUTPUT_DIRECTORY ${RETHERM_PY_BUILD_DIR}/retherm)
endif()

# Type stubs (_core.pyi) next to the module, when pybind11-stubgen is installed.
execute_process(COMMAND "${Python_EXECUTABLE}" -c "import pybind11_stubgen"
                RESULT_VARIABLE _no_stubgen OUTPUT_QUIET ERROR_QUIET)
if(NOT SKBUILD AND _no_stubgen EQUAL 0)
  add_custom_command(TARGET _core POST_BUILD
    COMMAND ${CMAKE_COMMAND} -E env "PYTHONPATH=${PROJECT_SOURCE_DIR}/python:${RETHERM_PY_BUILD_DIR}"
            "${Python_EXECUTABLE}" -m pybind11_stubgen retherm._core -o "${RETHERM_PY_BUILD_DIR}" --exit-code
    COMMENT "Type stubs for retherm._core"
    VERBATIM)
endif()
