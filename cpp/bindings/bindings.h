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

/// copy.copy() and copy.deepcopy() of a value type: a new C++ object, copied
/// (a plain struct holds no Python objects, so the two are the same).
template <typename T, typename... Options>
py::class_<T, Options...>& Copyable(py::class_<T, Options...>& c) {
  c.def("__copy__", [](const T& self) { return T(self); });
  c.def(
      "__deepcopy__", [](const T& self, const py::dict&) { return T(self); }, py::arg("memo"));
  return c;
}

}  // namespace retherm::bindings
