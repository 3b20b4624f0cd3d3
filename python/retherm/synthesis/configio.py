"""Writing the controller config the engine loads (``config/controller.toml``).

The controller sections (``[controller]``, ``[pid]``, ``[prefilter]``) come
from the synthesis; every other section (``[limits]``, ``[calibration]``,
``[aom]``, ``[supervisor]``) from a base config (default
``config/paper_pid.toml``), through the engine's own loader and emitter
(``retherm._core.LoadEngineConfigFile`` / ``ToToml``), so the file is in the
engine's schema by construction.  A free-form ``[provenance]`` table records
the achieved gamma, the uncertainty set, the models file's hash, the date
and the tool's version.  The written text is parsed back by the engine's
loader and the gains compared before the file is replaced.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from ..outputs import write_text_atomically
from .errors import SynthesisError
from .pid import Pid
from .verify import engine_config

__all__ = ["load_base", "render_config", "write_config", "read_pid"]


def load_base(path):
    """The engine config of `path` (the engine's loader; raises ValueError)."""
    import retherm._core as core

    return core.LoadEngineConfigFile(str(path))


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{k} = {_toml_value(x)}" for k, x in v.items()) + " }"
    if hasattr(v, "item"):  # numpy scalar
        return _toml_value(v.item())
    return json.dumps(str(v))


def render_config(pid: Pid, prefilter, base, provenance: dict, header: str = "") -> str:
    """The TOML text of the engine config with `pid`, `prefilter` and provenance.

    Parameters
    ----------
    pid : Pid
    prefilter : (num, den)
    base : EngineConfig
        Source of the non-controller sections.
    provenance : dict
        Flat mapping (values: str, numbers, lists, one-level dicts).
    header : str
        Comment lines put on top.
    """
    import retherm._core as core

    cfg = engine_config(pid, prefilter, base)
    lines = [f"# {h}" if h else "#" for h in header.splitlines()]
    text = ("\n".join(lines) + "\n\n" if lines else "") + core.ToToml(cfg).rstrip() + "\n"
    text += "\n[provenance]\n" + "".join(f"{k} = {_toml_value(v)}\n" for k, v in provenance.items())
    return text


def read_pid(cfg) -> Pid:
    """The :class:`Pid` of an engine config."""
    import retherm._core as core

    p = cfg.pid
    return Pid(p.kp_mw_per_c, p.ti_s, p.td_s, cfg.ts_s, core.Name(p.integrator))


def write_config(path, pid: Pid, prefilter, base, provenance: dict, header: str = "") -> str:
    """Render, check through the engine's parser, and write atomically; returns the text.

    Raises
    ------
    SynthesisError
        If the engine's loader rejects the text or does not round-trip the gains.
    """
    import retherm._core as core

    path = Path(path)
    text = render_config(pid, prefilter, base, provenance, header)
    try:
        back = core.ParseEngineConfig(text, str(path))
    except ValueError as exc:
        raise SynthesisError(f"the engine rejects the config it would write: {exc}") from exc
    got = read_pid(back)
    for name, a, b in (
        ("kp", got.kp_mw_per_c, pid.kp_mw_per_c),
        ("ti", got.ti_s, pid.ti_s),
        ("td", got.td_s, pid.td_s),
    ):
        if a != b:
            raise SynthesisError(f"config does not round-trip {name}: {a!r} != {b!r}")
    write_atomically(path, text)
    return text


def write_atomically(path: Path, text: str) -> None:
    """Write `text` to `path` so that a reader never sees half a config (mode 0644)."""
    write_text_atomically(path, text)
