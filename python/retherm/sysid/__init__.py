"""System identification of retinal irradiation sites.

Polynomial models ``A y = B/F u(t-nk) + C/D e`` (ARX, OE, ARMAX, Box-Jenkins)
estimated by least squares and prediction-error minimisation, for one data
set (:func:`fit`) or hundreds at once (:func:`identify_many`), with the
physical parameters tau and kappa, their confidence intervals, the paper's
Table 1 and the tau-kappa correlation.  See ``docs/sysid.md``.

Examples
--------
>>> import retherm.sysid as sid  # doctest: +SKIP
>>> m = sid.fit(y, u, structure="bj", nb=2, nc=1, nd=1, nf=1, nk=1, ts=1e-3)  # doctest: +SKIP
>>> m.tau_ms, m.kappa, m.bfr, m.to_control()  # doctest: +SKIP
"""

from .batch import DEFAULT_STRUCTURES, BatchResult, SetResult, identify_many
from .errors import DataFormatError, IdentificationError
from .estimate import fit, fit_stack, validate_record
from .io import Dataset, read_csv, read_directory, write_csv
from .pem import PemOptions
from .polynomial import STRUCTURES, Orders, PolynomialModel, best_fit_rate, make_orders
from .population import (
    PAPER_CORRELATION,
    PAPER_TABLE1,
    fit_correlation,
    format_table1,
    table1,
)

__all__ = [
    "DEFAULT_STRUCTURES",
    "PAPER_CORRELATION",
    "PAPER_TABLE1",
    "STRUCTURES",
    "BatchResult",
    "DataFormatError",
    "Dataset",
    "IdentificationError",
    "Orders",
    "PemOptions",
    "PolynomialModel",
    "SetResult",
    "best_fit_rate",
    "fit",
    "fit_correlation",
    "fit_stack",
    "format_table1",
    "identify_directory",
    "identify_many",
    "make_orders",
    "read_csv",
    "read_directory",
    "table1",
    "validate_record",
    "write_csv",
]


def identify_directory(
    directory, structures=DEFAULT_STRUCTURES, select="best", *, columns=None, pattern="*.csv", **kwargs
):
    """Read every CSV data set of ``directory`` and identify it.

    Parameters
    ----------
    directory : str or Path
    structures, select
        See :func:`identify_many`.
    columns : dict, optional
        Column-name mapping, see :func:`read_csv`.
    pattern : str, default "*.csv"
    **kwargs
        Passed to :func:`identify_many`.

    Returns
    -------
    result : BatchResult
    datasets : list of Dataset
    """
    datasets, errors = read_directory(directory, pattern, columns)
    res = identify_many(datasets, structures, select, read_errors=errors, **kwargs)
    return res, datasets
