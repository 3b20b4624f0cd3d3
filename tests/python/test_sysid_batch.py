"""Many data sets at once: the vectorised batch equals single fits; errors stay local."""

import numpy as np
import pytest
import retherm.sysid as sid
from retherm.sysid import synthetic
from retherm.sysid.io import Dataset

TS = 1e-3


@pytest.fixture(scope="module")
def sites():
    return synthetic.generate(24, seed=21)


@pytest.mark.parametrize("structure", ["arx", "oe", "armax", "bj"])
@pytest.mark.parametrize("ic", ["zero", "estimate"])
def test_batch_equals_single_fit(sites, structure, ic):
    Y = np.stack([s.delta_t_c for s in sites])
    U = np.stack([s.power_mw for s in sites])
    # 24 sets: the stacked path uses the vectorised time loop, fit() uses lfilter
    batch = sid.fit_stack(Y, U, structure, ts=TS, ic=ic)
    for i in (0, 5, 17):
        single = sid.fit(sites[i].delta_t_c, sites[i].power_mw, structure, ts=TS, ic=ic)
        np.testing.assert_allclose(batch[i].params, single.params, rtol=1e-7, atol=1e-10)
        assert batch[i].tau_ms == pytest.approx(single.tau_ms, rel=1e-7)
        assert batch[i].kappa == pytest.approx(single.kappa, rel=1e-7)
        assert batch[i].bfr == pytest.approx(single.bfr, abs=1e-7)
        assert batch[i].iterations == single.iterations


def test_identify_many_selection_and_local_errors(sites):
    ds = [Dataset(s.name, s.power_mw, s.delta_t_c, TS) for s in sites[:10]]
    bad_u = ds[3].power_mw.copy()
    bad_u[20] = np.nan
    ds[3] = Dataset("bad_nan.csv", bad_u, ds[3].delta_t_c, TS)
    ds[6] = Dataset("flat.csv", np.full(50, 20.0), ds[6].delta_t_c, TS)
    ds.append(Dataset("short.csv", sites[0].power_mw[:12], sites[0].delta_t_c[:12], TS))
    ds.append(
        Dataset(
            "longer.csv",
            np.r_[sites[1].power_mw, sites[1].power_mw[-1:].repeat(30)],
            np.r_[sites[1].delta_t_c, sites[1].delta_t_c[-1:].repeat(30)],
            TS,
        )
    )
    res = sid.identify_many(ds, select="best", progress=False)
    failed = {s.name: s.errors["*"] for s in res.failed}
    assert set(failed) == {"bad_nan.csv", "flat.csv", "short.csv"}
    assert "bad_nan.csv" in failed["bad_nan.csv"] and "non-finite" in failed["bad_nan.csv"]
    assert "constant" in failed["flat.csv"]
    assert "too short" in failed["short.csv"]
    ok = [s for s in res.sets if s.model is not None]
    assert len(ok) == 9
    for s in ok:
        assert s.chosen == max(s.models, key=lambda k: s.models[k].bfr)
        assert set(s.models) == {"arx", "oe", "armax", "bj"}
    # a set of a different length goes through its own group, same answer as fit()
    longer = next(s for s in ok if s.name == "longer.csv")
    single = sid.fit(ds[-1].delta_t_c, ds[-1].power_mw, "bj", ts=TS)
    assert longer.models["bj"].tau_ms == pytest.approx(single.tau_ms, rel=1e-7)
    forced = sid.identify_many(ds[:3], structures=("oe", "bj"), select="bj", progress=False)
    assert all(s.chosen == "bj" for s in forced.sets)
    aic = sid.identify_many(ds[:3], select="aic", progress=False)
    for s in aic.sets:
        assert s.chosen == min(s.models, key=lambda k: s.models[k].aic)


def test_batch_summary_and_json(sites):
    ds = [Dataset(s.name, s.power_mw, s.delta_t_c, TS) for s in sites]
    res = sid.identify_many(ds, structures=("bj",), select="bj", progress=False)
    doc = res.to_dict()
    assert doc["summary"]["n"] + doc["summary"]["n_excluded"] == len(sites)
    for key in ("bfr", "tau_ms", "kappa"):
        assert set(doc["summary"][key]) == {"min", "max", "mean", "std"}
    c = doc["correlation"]
    assert {"slope_per_s", "intercept", "band"} <= set(c)
    assert set(c["fits"]) == {"york", "deming", "ols"}
    d0 = doc["datasets"][0]
    m = d0["models"]["bj"]
    assert {"tau_ms", "kappa", "bfr", "A", "B", "C", "D", "F", "nk"} <= set(m)
    assert d0["chosen"] == "bj"


def test_bad_arguments():
    with pytest.raises(ValueError, match="unknown structure"):
        sid.identify_many([], structures=("xyz",), progress=False)
    with pytest.raises(ValueError, match="select"):
        sid.identify_many([], structures=("oe",), select="bj", progress=False)
