"""The models file of ``tools/identify.py`` (``models.json``): its one writer and its one reader.

What :func:`write` writes (the document of :meth:`retherm.sysid.batch.BatchResult.to_dict`,
plus ``lcm_logs`` with ``--lcm-log``):

* ``structures``, ``select``, ``ic``: what was fitted and how one model was chosen per data set;
* ``datasets``: a list of ``{name, file, chosen, models: {structure: {tau_ms, kappa, bfr, flags,
  ...}}, errors[, metadata]}``;
* ``summary`` (Table 1 over the chosen, unflagged models): ``{bfr, tau_ms, kappa: {min, max, mean,
  std}, n, n_flagged, structure_counts}``, and ``summary_including_flagged``;
* ``correlation`` (Eq. 4 fitted): ``{slope_per_s, intercept, band, method, n, fits, paper, ...}``;
* ``failed``: ``{name: {structure: message}}``.

:func:`read` gives a :class:`ModelsFile` (the bytes' SHA-256 and the JSON document); its methods
check what they are asked for and raise :class:`ModelsFileError` naming the file and the key
(``"models.json: missing key 'summary.tau_ms.min'"``) or the data set
(``"models.json, datasets[3]: a data set must be an object, got 1"``).  The error's ``kind`` says
what went wrong (:data:`READ`, :data:`ENCODING`, :data:`JSON`, :data:`STRUCTURE`, :data:`VALUE`) and
``cause`` holds the exception underneath, so that a caller can raise its own error type with its own
words.

This module imports only the standard library and :mod:`retherm.outputs`.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path

from retherm.outputs import write_text_atomically

__all__ = [
    "ENCODING",
    "JSON",
    "READ",
    "STRUCTURE",
    "SUMMARY_QUANTITIES",
    "SUMMARY_STATS",
    "VALUE",
    "DatasetModel",
    "ModelsFile",
    "ModelsFileError",
    "is_models_file",
    "read",
    "to_text",
    "write",
]

#: kinds of ModelsFileError: the file cannot be read; its bytes are not text; its text is not JSON;
#: a key is missing or an object is of the wrong type; a value is not a finite number
READ, ENCODING, JSON, STRUCTURE, VALUE = "read", "encoding", "json", "structure", "value"

#: the quantities of Table 1 in ``summary`` and their statistics
SUMMARY_QUANTITIES = ("bfr", "tau_ms", "kappa")
SUMMARY_STATS = ("min", "max", "mean", "std")
#: the figures of the fitted Eq. 4 in ``correlation``
CORRELATION_FIGURES = ("slope_per_s", "intercept", "band")
#: the keys that make a JSON document a models file (what identify may write over)
_IDENTIFYING_KEYS = frozenset({"datasets", "summary"})


class ModelsFileError(ValueError):
    """A models file that cannot be read or lacks what is asked of it.

    ``str(err)`` is ``"<where>: <problem>"`` (where: the file, or the file and the data set).

    Attributes
    ----------
    path : Path
        The file.
    problem : str
        What is wrong, without the place.
    kind : str
        :data:`READ`, :data:`ENCODING`, :data:`JSON`, :data:`STRUCTURE` or :data:`VALUE`.
    key : str or None
        The dotted key concerned (``"summary.tau_ms.min"``), if any.
    cause : Exception or None
        The exception underneath (OSError, UnicodeDecodeError, JSONDecodeError), if any.
    """

    def __init__(self, path, problem: str, *, kind: str, key: str | None = None, cause=None, where: str | None = None):
        super().__init__(f"{where or path}: {problem}")
        self.path = Path(path)
        self.problem = problem
        self.kind = kind
        self.key = key
        self.cause = cause


_REQUIRED = object()  # DatasetModel.number without a default


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


@dataclass(frozen=True)
class DatasetModel:
    """One data set's model of one structure, as the file has it."""

    index: int  #: position in ``datasets``
    name: str  #: the data set's name (``dataset<index>`` when it has none)
    structure: str
    model: Mapping  #: the model's object: tau_ms, kappa, bfr, flags, ...
    where: str  #: ``"<file>, datasets[<index>], models.<structure>"``, for messages
    path: Path

    @property
    def flagged(self) -> bool:
        """Whether the model carries flags (e.g. a poorly determined tau)."""
        return bool(self.model.get("flags"))

    @property
    def flags(self) -> list[str]:
        """The model's flags (empty if none)."""
        flags = self.model.get("flags") or []
        if not (isinstance(flags, list) and all(isinstance(f, str) for f in flags)):
            raise ModelsFileError(
                self.path, f"'flags' must be a list of names, got {flags!r:.40}", kind=STRUCTURE, where=self.where
            )
        return list(flags)

    def number(self, key: str, default=_REQUIRED) -> float:
        """The model's `key` (``"tau_ms"``, ``"kappa"``, ``"bfr"`` ...) as a finite float; `default`
        (if given) when the key is missing or null."""
        value = self.model.get(key)
        if value is None and default is not _REQUIRED:
            return default
        if key not in self.model:
            raise ModelsFileError(self.path, f"missing key '{key}'", kind=STRUCTURE, key=key, where=self.where)
        if not _is_number(value):
            raise ModelsFileError(
                self.path, f"key '{key}' is {value!r}, not a finite number", kind=VALUE, key=key, where=self.where
            )
        return float(value)


@dataclass(frozen=True)
class ModelsFile:
    """A models file read: its path, the SHA-256 of its bytes and its JSON document (unchecked)."""

    path: Path
    sha256: str
    doc: object

    # -- any key ------------------------------------------------------------------------
    def get(self, key: str):
        """The value at the dotted `key` (``"summary.tau_ms.min"``), whatever it is."""
        keys = key.split(".")
        node = self.doc
        for i, k in enumerate(keys):
            if not isinstance(node, dict) or k not in node:
                sub = ".".join(keys[: i + 1])
                raise ModelsFileError(self.path, f"missing key '{sub}'", kind=STRUCTURE, key=sub)
            node = node[k]
        return node

    def number(self, key: str) -> float:
        """The value at the dotted `key` as a finite float."""
        node = self.get(key)
        if not _is_number(node):
            raise ModelsFileError(self.path, f"key '{key}' is {node!r}, not a finite number", kind=VALUE, key=key)
        return float(node)

    def _object(self, key: str) -> dict:
        """A copy of the object at the dotted `key`."""
        node = self.get(key)
        if not isinstance(node, dict):
            raise ModelsFileError(
                self.path, f"key '{key}' must be an object, got {node!r:.40}", kind=STRUCTURE, key=key
            )
        return dict(node)

    def _figures(self, key: str, names) -> dict:
        """The object at `key` with its `names` checked: all finite numbers (as floats) or all null."""
        out = self._object(key)
        if all(n in out and out[n] is None for n in names):  # written so when there was nothing to compute it from
            return out
        for n in names:
            out[n] = self.number(f"{key}.{n}")
        return out

    # -- the population -----------------------------------------------------------------
    def summary(self, quantities=SUMMARY_QUANTITIES) -> dict:
        """``summary`` (Table 1): each of `quantities` an object of ``min, max, mean, std``, all
        finite numbers (floats) or all null (no unflagged model); the other keys as they are."""
        out = self._object("summary")
        for q in quantities:
            out[q] = self._figures(f"summary.{q}", SUMMARY_STATS)
        return out

    def correlation(self) -> dict:
        """``correlation`` (Eq. 4 fitted): ``slope_per_s, intercept, band`` finite numbers (floats) or
        all null (fewer than 3 usable models); ``method``, ``n``, ``fits`` ... as they are."""
        return self._figures("correlation", CORRELATION_FIGURES)

    @property
    def select(self):
        """How identify chose a model per data set (``"best"``, ``"aic"`` or a structure; None if not said)."""
        return self.doc.get("select") if isinstance(self.doc, dict) else None

    def failed(self) -> dict:
        """``failed``: the data sets without any model, name: {structure: message} (empty if none)."""
        node = self.doc.get("failed") if isinstance(self.doc, dict) else None
        if node is None:
            return {}
        if not isinstance(node, dict):
            raise ModelsFileError(self.path, f"key 'failed' must be an object, got {node!r:.40}", kind=STRUCTURE)
        return dict(node)

    # -- the data sets ------------------------------------------------------------------
    def datasets(self) -> list:
        """``datasets``, a list (its entries unchecked: :meth:`models` checks them)."""
        sets = self.doc.get("datasets") if isinstance(self.doc, dict) else None
        if not isinstance(sets, list):
            raise ModelsFileError(
                self.path,
                "not a models file of tools/identify.py (needs a list 'datasets')",
                kind=STRUCTURE,
                key="datasets",
            )
        return sets

    def models(self, structure: str | None = None, *, include_flagged: bool = True) -> Iterator[DatasetModel]:
        """Each data set's model of `structure` (None: the one identify chose, its ``chosen``, else the
        file's ``select``), in the file's order; data sets without one are left out, and flagged models
        too unless `include_flagged`.  A malformed data set raises ModelsFileError when it is reached."""
        select = self.select
        for i, s in enumerate(self.datasets()):
            where = f"{self.path}, datasets[{i}]"
            if not isinstance(s, dict):
                raise ModelsFileError(
                    self.path, f"a data set must be an object, got {s!r:.40}", kind=STRUCTURE, where=where
                )
            models = s.get("models") or {}
            if not isinstance(models, dict):
                raise ModelsFileError(
                    self.path,
                    f"'models' must be an object of structure: model, got {models!r:.40}",
                    kind=STRUCTURE,
                    where=where,
                )
            st = structure if structure is not None else (s.get("chosen") or select)
            if st is None:
                continue
            if not isinstance(st, str):
                raise ModelsFileError(
                    self.path, f"'chosen' must be the name of a structure, got {st!r:.40}", kind=STRUCTURE, where=where
                )
            m = models.get(st)
            if m is not None and not isinstance(m, dict):
                raise ModelsFileError(
                    self.path, f"models.{st} must be an object, got {m!r:.40}", kind=STRUCTURE, where=where
                )
            if not m or (m.get("flags") and not include_flagged):
                continue
            name = str(s.get("name", f"dataset{i}"))
            yield DatasetModel(i, name, st, m, f"{where}, models.{st}", self.path)

    def chosen_models(self, *, include_flagged: bool = True) -> Iterator[DatasetModel]:
        """The model identify chose for each data set (see :meth:`models`)."""
        return self.models(None, include_flagged=include_flagged)


def read(path: Path | str) -> ModelsFile:
    """Read a models file: its bytes (hashed) and its JSON (UTF-8, or UTF-16/32 as JSON allows).

    Raises
    ------
    ModelsFileError
        Of kind READ (``"cannot read models file: ..."``), ENCODING (``"not UTF-8 text (...)"``) or
        JSON (``"not JSON: ..."``).
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise ModelsFileError(path, f"cannot read models file: {exc}", kind=READ, cause=exc) from exc
    try:
        doc = json.loads(raw)
    except UnicodeDecodeError as exc:
        raise ModelsFileError(path, f"not UTF-8 text ({exc})", kind=ENCODING, cause=exc) from exc
    except ValueError as exc:
        raise ModelsFileError(path, f"not JSON: {exc}", kind=JSON, cause=exc) from exc
    return ModelsFile(path, hashlib.sha256(raw).hexdigest(), doc)


def is_models_file(path: Path | str) -> bool:
    """Whether `path` is a JSON document with the keys identify writes (replacing it loses nothing
    that a rerun does not give back)."""
    try:
        doc = read(path).doc
    except ModelsFileError:
        return False
    return isinstance(doc, dict) and _IDENTIFYING_KEYS <= doc.keys()


def _jsonable(x):
    try:
        return float(x)
    except (TypeError, ValueError):
        return str(x)


def to_text(doc: Mapping) -> str:
    """The text of a models file for `doc` (strict JSON: no NaN or infinity)."""
    if not (isinstance(doc, Mapping) and _IDENTIFYING_KEYS <= doc.keys()):
        raise ValueError(f"a models file needs the keys {sorted(_IDENTIFYING_KEYS)}")
    return json.dumps(doc, indent=1, allow_nan=False, default=_jsonable)


def write(path: Path | str, doc: Mapping) -> Path:
    """Write `doc` (:meth:`BatchResult.to_dict`, with ``lcm_logs`` if any) as the models file `path`,
    whole or not at all (:func:`retherm.outputs.write_text_atomically`; raises OSError)."""
    return write_text_atomically(path, to_text(doc))
