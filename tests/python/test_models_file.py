"""The models file of tools/identify.py: one writer, one reader; what is wrong is named with its file and key."""

from __future__ import annotations

import hashlib
import json
import math

import pytest
from retherm.band import UncertaintySet, UncertaintySetError
from retherm.campaign import sites
from retherm.cli import gen_data
from retherm.sysid import cli as identify
from retherm.sysid import models_file as mf


def _doc(**extra) -> dict:
    """A small document of the layout identify writes (two data sets, one flagged BJ model)."""
    stats = {"min": 1.0, "max": 2.0, "mean": 1.5, "std": 0.5}
    doc = {
        "structures": ["oe", "bj"],
        "select": "best",
        "ic": "zero",
        "datasets": [
            {
                "name": "a.csv",
                "file": "d/a.csv",
                "chosen": "bj",
                "models": {
                    "bj": {"tau_ms": 12.0, "kappa": 0.5, "bfr": 91.0, "flags": []},
                    "oe": {"tau_ms": 13.0, "kappa": 0.6, "bfr": 90.0, "flags": []},
                },
                "errors": {},
            },
            {
                "name": "b.csv",
                "file": "d/b.csv",
                "chosen": "oe",
                "models": {
                    "bj": {"tau_ms": 99.0, "kappa": 0.9, "bfr": 85.0, "flags": ["tau_poorly_determined"]},
                    "oe": {"tau_ms": 30.0, "kappa": 0.8, "bfr": 88.0, "flags": []},
                },
                "errors": {},
            },
        ],
        "summary": {"bfr": dict(stats), "tau_ms": {**stats, "min": 12.0, "max": 30.0}, "kappa": dict(stats), "n": 2},
        "summary_including_flagged": {},
        "correlation": {"slope_per_s": 17.0, "intercept": 0.35, "band": 0.25, "method": "york", "n": 2, "fits": {}},
        "failed": {"c.csv": {"*": "constant input"}},
    }
    doc.update(extra)
    return doc


def _write(tmp_path, doc, name="models.json"):
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


def test_round_trip_write_then_read(tmp_path):
    doc = _doc()
    path = mf.write(tmp_path / "sub" / "models.json", doc)
    assert json.loads(path.read_text()) == doc and mf.is_models_file(path)
    back = mf.read(path)
    assert back.path == path and back.doc == doc
    assert back.sha256 == hashlib.sha256(path.read_bytes()).hexdigest()
    assert back.summary()["tau_ms"] == {"min": 12.0, "max": 30.0, "mean": 1.5, "std": 0.5}
    assert back.summary()["n"] == 2
    corr = back.correlation()
    assert (corr["slope_per_s"], corr["intercept"], corr["band"], corr["method"]) == (17.0, 0.35, 0.25, "york")
    assert back.select == "best" and back.failed() == {"c.csv": {"*": "constant input"}}
    chosen = list(back.chosen_models())
    assert [(m.name, m.structure, m.number("tau_ms")) for m in chosen] == [("a.csv", "bj", 12.0), ("b.csv", "oe", 30.0)]
    assert chosen[1].where == f"{path}, datasets[1], models.oe"
    assert chosen[0].number("aic", math.nan) != chosen[0].number("aic", math.nan)  # a default for what is not there
    assert chosen[0].number("bfr", math.nan) == 91.0
    bj = list(back.models("bj"))
    assert [(m.index, m.flagged, m.flags) for m in bj] == [(0, False, []), (1, True, ["tau_poorly_determined"])]
    assert [m.index for m in back.models("bj", include_flagged=False)] == [0]


def test_the_writer_is_strict_json_of_a_models_file(tmp_path):
    with pytest.raises(ValueError):  # no NaN in a models file
        mf.write(tmp_path / "m.json", _doc(ic=float("nan")))
    with pytest.raises(ValueError, match="needs the keys"):
        mf.write(tmp_path / "m.json", {"datasets": []})
    assert not (tmp_path / "m.json").exists()


def test_what_is_not_a_models_file(tmp_path):
    assert not mf.is_models_file(tmp_path / "absent.json")
    assert not mf.is_models_file(_write(tmp_path, {"mine": 1}))
    assert not mf.is_models_file(_write(tmp_path, [1, 2]))
    (tmp_path / "text.json").write_text("{not json")
    assert not mf.is_models_file(tmp_path / "text.json")
    assert mf.is_models_file(_write(tmp_path, {"datasets": [], "summary": {}}))


def test_unreadable_undecodable_and_not_json_are_named(tmp_path):
    with pytest.raises(mf.ModelsFileError, match="absent.json: cannot read models file: ") as exc:
        mf.read(tmp_path / "absent.json")
    assert exc.value.kind == mf.READ and isinstance(exc.value.cause, OSError)
    latin1 = tmp_path / "latin1.json"
    latin1.write_bytes(b'{"name": "sit\xe9"}')
    with pytest.raises(mf.ModelsFileError, match=r"latin1.json: not UTF-8 text \(") as exc:
        mf.read(latin1)
    assert exc.value.kind == mf.ENCODING
    (tmp_path / "bad.json").write_text('{"datasets": [')
    with pytest.raises(mf.ModelsFileError, match="bad.json: not JSON: Expecting value") as exc:
        mf.read(tmp_path / "bad.json")
    assert exc.value.kind == mf.JSON and exc.value.path == tmp_path / "bad.json"


@pytest.mark.parametrize(
    "change, ask, message",
    [
        (lambda d: d.pop("summary"), lambda f: f.summary(), "missing key 'summary'"),
        (lambda d: d["summary"]["tau_ms"].pop("min"), lambda f: f.summary(), "missing key 'summary.tau_ms.min'"),
        (lambda d: d["summary"].update(kappa=[1]), lambda f: f.summary(), "key 'summary.kappa' must be an object"),
        (
            lambda d: d["summary"]["bfr"].update(std="x"),
            lambda f: f.summary(),
            "key 'summary.bfr.std' is 'x', not a finite number",
        ),
        (
            lambda d: d["summary"]["bfr"].update(max=True),
            lambda f: f.summary(),
            "key 'summary.bfr.max' is True, not a finite number",
        ),
        (
            lambda d: d["summary"]["bfr"].update(max=None),
            lambda f: f.summary(),
            "key 'summary.bfr.max' is None, not a finite number",  # all null or none
        ),
        (lambda d: d.pop("correlation"), lambda f: f.correlation(), "missing key 'correlation'"),
        (lambda d: d["correlation"].pop("band"), lambda f: f.correlation(), "missing key 'correlation.band'"),
        (
            lambda d: d["correlation"].update(intercept=float("inf")),
            lambda f: f.correlation(),
            "key 'correlation.intercept' is inf, not a finite number",
        ),
        (lambda d: d.update(summary=3), lambda f: f.number("summary.tau_ms.min"), "missing key 'summary.tau_ms'"),
        (lambda d: d.pop("datasets"), lambda f: f.datasets(), "(needs a list 'datasets')"),
        (lambda d: d.update(datasets={}), lambda f: list(f.models("bj")), "(needs a list 'datasets')"),
        (
            lambda d: d["datasets"].append(1),
            lambda f: list(f.models("bj")),
            "datasets[2]: a data set must be an object",
        ),
        (
            lambda d: d["datasets"][1].update(models=[1]),
            lambda f: list(f.models("bj")),
            "datasets[1]: 'models' must be an object of structure: model, got [1]",
        ),
        (
            lambda d: d["datasets"][0]["models"].update(bj="x"),
            lambda f: list(f.models("bj")),
            "datasets[0]: models.bj must be an object, got 'x'",
        ),
        (
            lambda d: d["datasets"][0].update(chosen=["bj"]),
            lambda f: list(f.chosen_models()),
            "datasets[0]: 'chosen' must be the name of a structure",
        ),
        (
            lambda d: d["datasets"][0]["models"]["bj"].pop("tau_ms"),
            lambda f: next(f.models("bj")).number("tau_ms"),
            "datasets[0], models.bj: missing key 'tau_ms'",
        ),
        (
            lambda d: d["datasets"][0]["models"]["bj"].update(kappa="0.5"),
            lambda f: next(f.models("bj")).number("kappa"),
            "datasets[0], models.bj: key 'kappa' is '0.5', not a finite number",
        ),
        (
            lambda d: d["datasets"][0]["models"]["bj"].update(flags="x"),
            lambda f: next(f.models("bj")).flags,
            "datasets[0], models.bj: 'flags' must be a list of names",
        ),
        (lambda d: d.update(failed=[1]), lambda f: f.failed(), "key 'failed' must be an object"),
    ],
)
def test_each_malformed_input_is_named_with_the_file_and_key(tmp_path, change, ask, message):
    doc = _doc()
    change(doc)
    path = _write(tmp_path, doc)
    with pytest.raises(mf.ModelsFileError) as exc:
        ask(mf.read(path))
    assert str(exc.value).startswith(str(path)) and message in str(exc.value), str(exc.value)
    assert exc.value.kind in (mf.STRUCTURE, mf.VALUE)


def test_a_population_without_figures_is_all_null_not_malformed(tmp_path):
    none = {"min": None, "max": None, "mean": None, "std": None}
    doc = _doc(correlation={"n": 1, "method": "york", "slope_per_s": None, "intercept": None, "band": None})
    doc["summary"]["kappa"] = dict(none)
    f = mf.read(_write(tmp_path, doc))
    assert f.summary()["kappa"] == none and f.correlation()["slope_per_s"] is None


def test_a_data_set_without_the_model_is_left_out_and_chosen_falls_back_to_select(tmp_path):
    doc = _doc(select="oe")
    doc["datasets"][0]["chosen"] = None
    doc["datasets"][1]["models"].pop("bj")
    doc["datasets"].append({"models": {"bj": {}}})  # an empty model: left out
    doc["datasets"].append({"models": None, "chosen": "bj"})  # no models: left out
    f = mf.read(_write(tmp_path, doc))
    assert [(m.name, m.structure) for m in f.chosen_models()] == [("a.csv", "oe"), ("b.csv", "oe")]
    assert [m.index for m in f.models("bj")] == [0]
    doc["datasets"].append({"models": {"bj": {"tau_ms": 20.0}}})
    assert [m.name for m in mf.read(_write(tmp_path, doc)).models("bj")][-1] == "dataset4"


@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    """A models file written by the real identification (gen_data, then identify)."""
    root = tmp_path_factory.mktemp("identified")
    assert gen_data.main(["--sets", "8", "--seed", "5", "--out", str(root / "data")]) == 0
    out = root / "models.json"
    argv = [str(root / "data"), "--out", str(out), "--structures", "oe,bj", "--select", "bj", "--no-progress"]
    assert identify.main(argv) == 0
    return out


def test_a_models_file_of_the_real_identification(identified, capsys):
    f = mf.read(identified)
    assert mf.is_models_file(identified) and f.select == "bj" and f.failed() == {}
    assert len(f.datasets()) == 8
    summary, corr = f.summary(), f.correlation()
    chosen = list(f.chosen_models())
    assert len(chosen) == 8 and {m.structure for m in chosen} == {"bj"}
    taus = [m.number("tau_ms") for m in chosen if not m.flagged]
    assert summary["tau_ms"]["min"] == min(taus) and summary["tau_ms"]["max"] == max(taus)
    assert summary["n"] == len(taus) and isinstance(corr["slope_per_s"], float) and corr["method"] == "york"
    # its readers: the band of sites and the sites of a campaign
    band = UncertaintySet.from_models_json(identified)
    assert (band.tau_min_ms, band.tau_max_ms) == (summary["tau_ms"]["min"], summary["tau_ms"]["max"])
    assert (band.slope_per_s, band.intercept, band.band) == (corr["slope_per_s"], corr["intercept"], corr["band"])
    assert band.sha256 == f.sha256 and band.source == str(identified)
    assert [(s.name, s.tau_ms) for s in sites.model_sites(identified)] == [
        (m.name.removesuffix(".csv"), m.number("tau_ms")) for m in f.models("bj", include_flagged=False)
    ]
    # identify knows its own file (is_models_file) and writes over it
    argv = [str(identified.parent / "data"), "--out", str(identified), "--structures", "bj", "--no-progress"]
    assert identify.main(argv) == 0 and "wrote" in capsys.readouterr().out
    assert mf.read(identified).doc["structures"] == ["bj"]


def test_the_readers_keep_their_own_errors_and_words(tmp_path):
    latin1 = tmp_path / "latin1.json"
    latin1.write_bytes(b'{"name": "sit\xe9"}')
    with pytest.raises(UncertaintySetError, match=r"latin1.json: not valid JSON: 'utf-8' codec"):
        UncertaintySet.from_models_json(latin1)
    with pytest.raises(sites.SiteSourceError, match=r"latin1.json: not UTF-8 text \('utf-8' codec"):
        sites.model_sites(latin1)
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(UncertaintySetError, match="bad.json: not valid JSON: Expecting"):
        UncertaintySet.from_models_json(tmp_path / "bad.json")
    with pytest.raises(
        sites.SiteSourceError, match=r"bad.json: not a models file of tools/identify.py \(not JSON: Exp"
    ):
        sites.model_sites(tmp_path / "bad.json")
    for read, error in (
        (UncertaintySet.from_models_json, UncertaintySetError),
        (sites.model_sites, sites.SiteSourceError),
    ):
        with pytest.raises(error, match="absent.json: cannot read models file: "):
            read(tmp_path / "absent.json")
    with pytest.raises(UncertaintySetError, match=r"models.json: missing key 'correlation.band'"):
        doc = _doc()
        doc["correlation"].pop("band")
        UncertaintySet.from_models_json(_write(tmp_path, doc))
    doc = _doc()
    doc["datasets"][0]["models"]["bj"]["flags"] = ["x"]
    with pytest.raises(sites.SiteSourceError, match="models.json: no unflagged bj model to draw sites from"):
        sites.model_sites(_write(tmp_path, doc))
