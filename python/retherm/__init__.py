"""retherm: temperature-controlled retinal laser therapy.

The compiled core (`retherm._core`) and the generated LCM message modules
(`retherm.msgs`) are built by CMake. In a development checkout they live in
``build/python/retherm``; ``extend_path`` lets this package span both folders.
"""

from pkgutil import extend_path

__path__ = extend_path(__path__, __name__)
__version__ = "0.1.0"
