#include <pybind11/stl.h>

#include "bindings.h"
#include "retherm/io/config_toml.h"

namespace retherm::bindings {

void DefineConfig(py::module_& m) {
  using namespace retherm::io;
  m.def("ParseEngineConfig", &ParseEngineConfig, py::arg("toml_text"), py::arg("source") = "<string>",
        "Parse and validate an engine config from TOML text (raises ValueError naming the field).");
  m.def("LoadEngineConfigFile", &LoadEngineConfigFile, py::arg("path"),
        "Read, parse and validate an engine config file (the engine's own loader).");
  m.def("ToToml", &ToToml, py::arg("config"));
  m.def("Describe", &Describe, py::arg("config"));
}

}  // namespace retherm::bindings
