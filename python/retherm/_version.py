"""The one place of retherm's version.

``retherm.__version__`` is this; the wheel's metadata reads it (pyproject.toml,
scikit-build-core's regex provider) and so does CMake (the top-level
CMakeLists.txt parses it into ``project(retherm VERSION ...)``, which the
compiled ``retherm._core.__version__`` carries). Keep it ``"X.Y.Z"``: CMake
project versions are numeric.
"""

__version__ = "0.1.0"
