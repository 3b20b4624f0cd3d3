#include "bindings.h"

PYBIND11_MODULE(_core, m) {
  m.doc() = "retherm's C++ core: the exact code the 1 kHz engine and the plant run.";
  m.attr("__version__") = RETHERM_VERSION;
  retherm::bindings::DefineControl(m);
  retherm::bindings::DefineOa(m);
  retherm::bindings::DefineEngine(m);  // before plant: LaserParams holds an AomCurve
  retherm::bindings::DefinePlant(m);
  retherm::bindings::DefineSim(m);
  retherm::bindings::DefineConfig(m);
}
