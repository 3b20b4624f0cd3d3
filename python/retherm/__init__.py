"""retherm: temperature-controlled retinal laser therapy.

The compiled core ``retherm._core`` (the C++ engine, PID, OA calibration,
plant model and simulated shots, with their C++ names) is re-exported here.
The generated LCM message modules (``retherm.oa_sample_t`` ...) and ``_core``
are built by CMake; in a development checkout they live in
``build/python/retherm``, which ``extend_path`` joins to this package; in an
installed wheel they are in the package itself, with the engine and plant
executables (``retherm/bin``, see :func:`retherm.processes.executable`) and the
shipped configs (:mod:`retherm.configs`).
"""

from pkgutil import extend_path

from retherm._version import __version__  # noqa: F401 - the one source of the version

__path__ = extend_path(__path__, __name__)

try:
    from retherm._core import *  # noqa: F403
    from retherm._core import EngineConfig, SimulateShot, SimulateShotMetrics  # noqa: F401
except ImportError as e:  # pragma: no cover - only in an unbuilt checkout
    raise ImportError("retherm._core is not built: run `make build` in the checkout (or `pip install .`)") from e

# Generated messages that nest another find it as ``retherm.<type>`` (as in the
# package __init__ that lcm-gen writes): bind the nested types here.
try:
    from retherm.dead_time_t import dead_time_t  # noqa: F401
    from retherm.loop_timing_t import loop_timing_t  # noqa: F401
except ImportError:  # pragma: no cover - built without the LCM apps
    pass
