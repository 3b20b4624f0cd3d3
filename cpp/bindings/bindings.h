#pragma once

#include <pybind11/pybind11.h>

namespace retherm::bindings {

namespace py = pybind11;

void DefineControl(py::module_& m);
void DefineOa(py::module_& m);
void DefinePlant(py::module_& m);
void DefineEngine(py::module_& m);
void DefineSim(py::module_& m);
void DefineConfig(py::module_& m);

}  // namespace retherm::bindings
