#include <pybind11/stl.h>

#include "bindings.h"
#include "retherm/control/pid.h"
#include "retherm/engine/engine.h"
#include "retherm/engine/engine_config.h"
#include "retherm/enum_names.h"
#include "retherm/io/config_toml.h"

namespace retherm::bindings {
namespace {

/// `table` as a Python dict {name: value}, in the table's order.
template <typename Enum, std::size_t N>
py::dict NameTable(const EnumName<Enum> (&table)[N]) {
  py::dict d;
  for (const EnumName<Enum>& e : table) d[py::str(e.name)] = py::cast(e.value);
  return d;
}

/// Name(value) for an enum with a name table: the name config files and messages use.
template <typename Enum, std::size_t N>
void DefineName(py::module_& m, const EnumName<Enum> (&table)[N]) {
  m.def(
      "Name", [&table](Enum value) { return std::string(NameOf(table, value)); }, py::arg("value"),
      "The name of `value` as config files and messages spell it (the same table the TOML loader reads).");
}

}  // namespace

void DefineConfig(py::module_& m) {
  using namespace retherm::io;
  m.def("ParseEngineConfig", &ParseEngineConfig, py::arg("toml_text"), py::arg("source") = "<string>",
        "Parse and validate an engine config from TOML text (raises ValueError naming the field).");
  m.def("LoadEngineConfigFile", &LoadEngineConfigFile, py::arg("path"),
        "Read, parse and validate an engine config file (the engine's own loader).");
  m.def("ToToml", &ToToml, py::arg("config"));
  m.def("Describe", &Describe, py::arg("config"));

  // The names of the config's enums, from the tables ToString() and the
  // TOML loader use (retherm/enum_names.h): {name: value}, in the order the
  // loader lists them; Name(value) the other way.
  m.attr("INTEGRATOR_FORM_NAMES") = NameTable(control::kIntegratorFormNames);
  m.attr("DERIVATIVE_FORM_NAMES") = NameTable(control::kDerivativeFormNames);
  m.attr("ANTI_WINDUP_NAMES") = NameTable(control::kAntiWindupNames);
  m.attr("CONTROLLER_TYPE_NAMES") = NameTable(engine::kControllerTypeNames);
  m.attr("CONTROLLER_USED_NAMES") = NameTable(engine::kControllerUsedNames);
  m.attr("DEAD_TIME_POLICY_NAMES") = NameTable(control::kDeadTimePolicyNames);
  DefineName(m, control::kIntegratorFormNames);
  DefineName(m, control::kDerivativeFormNames);
  DefineName(m, control::kAntiWindupNames);
  DefineName(m, engine::kControllerTypeNames);
  DefineName(m, engine::kControllerUsedNames);
}

}  // namespace retherm::bindings
