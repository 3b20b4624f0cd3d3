"""Identify many data sets with many structures at once.

Data sets are grouped by record length and sample time; each group is
stacked into ``(N, T)`` arrays and every structure is fitted to the whole
stack by :func:`retherm.sysid.estimate.fit_stack` (one vectorised time loop
for all data sets).  A data set that fails validation or identification gets
an error message naming it; the rest of the batch goes on.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from .errors import IdentificationError
from .estimate import DEFAULT_MAX_TAU_REL_STD, _min_samples, check_ic, fit_stack, validate_record
from .io import Dataset
from .pem import PemOptions
from .polynomial import STRUCTURES, PolynomialModel, make_orders
from .population import correlation_from_models, table1

__all__ = ["SetResult", "BatchResult", "identify_many", "DEFAULT_STRUCTURES"]

DEFAULT_STRUCTURES = ("arx", "oe", "armax", "bj")


@dataclass
class SetResult:
    """Identification results of one data set.

    Attributes
    ----------
    name : str
    models : dict
        Structure -> :class:`PolynomialModel` for the structures that worked.
    errors : dict
        Structure -> error message for those that did not (``"*"`` for a
        data error that stopped every structure).
    chosen : str or None
        The selected structure.
    path : str
        The data set's file.
    metadata : dict
        The data set's :attr:`Dataset.metadata` (e.g. the shot of an engine
        log), in the JSON when not empty.
    """

    name: str
    models: dict[str, PolynomialModel] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)
    chosen: str | None = None
    path: str = ""
    metadata: dict = field(default_factory=dict)

    @property
    def model(self) -> PolynomialModel | None:
        """The chosen model (None if nothing could be identified)."""
        return self.models.get(self.chosen) if self.chosen else None

    def to_dict(self) -> dict:
        """JSON-ready dictionary."""
        out = {
            "name": self.name,
            "file": self.path,
            "chosen": self.chosen,
            "models": {k: m.to_dict() for k, m in self.models.items()},
            "errors": dict(self.errors),
        }
        if self.metadata:
            out["metadata"] = dict(self.metadata)
        return out


@dataclass
class BatchResult:
    """Results of :func:`identify_many`."""

    sets: list[SetResult]
    structures: tuple[str, ...]
    select: str
    ic: str
    correlation_method: str = "york"
    band_coverage: float = 1.0

    @property
    def chosen_models(self) -> list[PolynomialModel]:
        """The chosen model of every data set that has one."""
        return [s.model for s in self.sets if s.model is not None]

    @property
    def failed(self) -> list[SetResult]:
        """Data sets without any model."""
        return [s for s in self.sets if s.model is None]

    def summary(self, include_flagged: bool = False) -> dict:
        """Table 1 over the chosen models (see :func:`population.table1`)."""
        out = table1(self.chosen_models, include_flagged)
        out["structure_counts"] = {st: sum(1 for s in self.sets if s.chosen == st) for st in self.structures}
        return out

    def correlation(self) -> dict:
        """tau-kappa correlation over the chosen, unflagged models."""
        return correlation_from_models(self.chosen_models, self.correlation_method, self.band_coverage)

    def to_dict(self) -> dict:
        """JSON-ready dictionary: data sets, summary (Table 1), correlation."""
        return {
            "structures": list(self.structures),
            "select": self.select,
            "ic": self.ic,
            "datasets": [s.to_dict() for s in self.sets],
            "summary": self.summary(),
            "summary_including_flagged": self.summary(include_flagged=True),
            "correlation": self.correlation(),
            "failed": {s.name: s.errors for s in self.failed},
        }


def _select(res: SetResult, select: str) -> None:
    if select == "best":
        good = {k: m for k, m in res.models.items() if np.isfinite(m.bfr)}
        res.chosen = max(good, key=lambda k: good[k].bfr) if good else None
    elif select == "aic":
        good = {k: m for k, m in res.models.items() if m.cost > 0}
        res.chosen = min(good, key=lambda k: good[k].aic) if good else None
    else:
        res.chosen = select if select in res.models else None
        if res.chosen is None and select not in res.errors:
            res.errors[select] = "structure not fitted"


def _structure_orders(structures: Iterable[str], select: str, orders, ic: str):
    """The structures in lower case and their orders, after checking them, `select` and `ic`.

    Raises
    ------
    ValueError
        An unknown structure, a `select` that is none of them, an `ic` a structure cannot take.
    """
    structures = tuple(s.lower() for s in structures)
    for st in structures:
        if st not in STRUCTURES:
            raise ValueError(f"unknown structure {st!r}; expected some of {sorted(STRUCTURES)}")
    if select not in ("best", "aic") and select not in structures:
        raise ValueError(f"select must be 'best', 'aic' or one of {structures}, got {select!r}")
    orders = orders or {}
    ord_of = {st: make_orders(st, **orders.get(st, {})) for st in structures}
    for st, o in ord_of.items():
        check_ic(ic, o, st)
    return structures, ord_of


def _group_valid_records(datasets: Sequence[Dataset], results: list[SetResult], ord_of: dict, ic: str):
    """The records that pass validation, grouped by (length, sample time); a record that fails gets its
    error in `results` (as ``"*"``).

    Returns
    -------
    groups : dict
        ``(T, ts_s)`` -> indices of the data sets.
    clean : dict
        Index -> validated ``(y, u)``.
    """
    groups: dict[tuple[int, float], list[int]] = {}
    clean: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    need = max(_min_samples(o, ic) for o in ord_of.values())
    for i, d in enumerate(datasets):
        try:
            y, u = validate_record(d.delta_t_c, d.power_mw, d.name, need)
        except IdentificationError as exc:
            results[i].errors["*"] = str(exc)
            continue
        clean[i] = (y, u)
        groups.setdefault((y.size, round(float(d.ts_s), 12)), []).append(i)
    return groups, clean


def _fit_groups(groups, clean, datasets, structures, ord_of, results, progress: bool, **fit_kw) -> None:
    """Fit every structure to every group's stack, storing models and errors in `results`; `fit_kw` go to
    :func:`fit_stack` (``ic``, ``options``, ``max_tau_rel_std``)."""
    bar = None
    if progress:
        from tqdm.auto import tqdm

        bar = tqdm(total=len(clean) * len(structures), unit="fit", desc="identify")
    try:
        for (_, ts), idx in groups.items():
            Y = np.stack([clean[i][0] for i in idx])
            U = np.stack([clean[i][1] for i in idx])
            names = [datasets[i].name for i in idx]
            for st in structures:
                out = fit_stack(Y, U, st, ord_of[st], ts=ts, names=names, **fit_kw)
                for i, r in zip(idx, out):
                    if isinstance(r, Exception):
                        results[i].errors[st] = str(r)
                    else:
                        results[i].models[st] = r
                if bar is not None:
                    bar.update(len(idx))
    finally:
        if bar is not None:
            bar.close()


def identify_many(
    datasets: Sequence[Dataset],
    structures: Iterable[str] = DEFAULT_STRUCTURES,
    select: str = "best",
    *,
    orders: dict[str, dict[str, int]] | None = None,
    ic: str = "zero",
    options: PemOptions | None = None,
    max_tau_rel_std: float = DEFAULT_MAX_TAU_REL_STD,
    progress: bool = True,
    read_errors: dict[str, str] | None = None,
    correlation_method: str = "york",
    band_coverage: float = 1.0,
) -> BatchResult:
    """Identify every data set with every structure and choose one model each.

    Parameters
    ----------
    datasets : sequence of Dataset
    structures : iterable of str, default ("arx", "oe", "armax", "bj")
    select : str, default "best"
        ``"best"``: the structure with the highest BFR per data set; ``"aic"``: the lowest Akaike criterion
        of the prediction errors; or a structure name to use that one for all (the paper uses ``"bj"``).
        Note that on the estimation data with zero initial state OE minimises the simulation error, so
        ``"best"`` tends to choose OE.
    orders : dict, optional
        Per-structure order overrides, e.g. ``{"bj": {"nf": 2}}``.
    ic : {"zero", "estimate", "exclude"}
        See :func:`retherm.sysid.fit`; ``"exclude"`` for ARX only.
    options : PemOptions
    max_tau_rel_std : float
        Models with ``std(tau)/tau`` above this are flagged.
    progress : bool, default True
        Show a tqdm progress bar (data sets x structures).
    read_errors : dict, optional
        File name -> message of files that could not be read; they are listed as failed data sets.
    correlation_method : {"york", "deming", "ols"}
    band_coverage : float

    Returns
    -------
    BatchResult
    """
    structures, ord_of = _structure_orders(structures, select, orders, ic)
    results = [SetResult(name=d.name, path=d.path, metadata=dict(d.metadata)) for d in datasets]
    for name, msg in (read_errors or {}).items():
        results.append(SetResult(name=name, errors={"*": msg}))
    groups, clean = _group_valid_records(datasets, results, ord_of, ic)
    fit_kw = dict(ic=ic, options=options, max_tau_rel_std=max_tau_rel_std)
    _fit_groups(groups, clean, datasets, structures, ord_of, results, progress, **fit_kw)
    for r in results:
        if r.models:
            _select(r, select)
    return BatchResult(
        sets=results,
        structures=structures,
        select=select,
        ic=ic,
        correlation_method=correlation_method,
        band_coverage=band_coverage,
    )
