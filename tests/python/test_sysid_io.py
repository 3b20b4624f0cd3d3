"""CSV reading, data errors that name the file, and the two command-line tools."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest
import retherm.sysid as sid

ROOT = Path(__file__).resolve().parents[2]


def _load_tool(name):
    spec = importlib.util.spec_from_file_location(name, ROOT / "tools" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def data_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("sysid_data")
    gen = _load_tool("gen_data")
    assert gen.main(["--sets", "12", "--seed", "5", "--out", str(out)]) == 0
    return out


def test_gen_data_writes_sets_and_truth(data_dir):
    files = sorted(p.name for p in data_dir.glob("site_*.csv"))
    assert len(files) == 12
    truth = np.genfromtxt(data_dir / "truth.csv", delimiter=",", names=True, dtype=None, encoding=None)
    assert truth.size == 12 and np.all(truth["tau_ms"] > 5) and np.all(truth["kappa"] > 0.2)
    d = sid.read_csv(data_dir / files[0])
    assert d.n_samples == 50 and d.ts_s == pytest.approx(1e-3)
    assert np.all(d.power_mw[:10] == 0) and d.power_mw[10] > 0


def test_read_csv_aliases_and_absolute_temperature(tmp_path):
    p = tmp_path / "trace.csv"
    t = np.arange(30) * 1.0
    u = np.r_[np.zeros(5), np.full(25, 40.0)]
    y = 37.0 + np.r_[np.zeros(6), np.linspace(0, 10, 24)]
    p.write_text(
        "# written by a lab tool\ntime_ms,laser_power_mw,temperature_c\n"
        + "".join(f"{a},{b},{c}\n" for a, b, c in zip(t, u, y))
    )
    d = sid.read_csv(p)
    np.testing.assert_allclose(d.delta_t_c, y - 37.0)
    assert d.ts_s == pytest.approx(1e-3)
    p2 = tmp_path / "trace2.csv"
    p2.write_text("elapsed_ms,cmd,meas\n" + "".join(f"{a},{b},{c}\n" for a, b, c in zip(t, u, y)))
    d2 = sid.read_csv(p2, columns={"t": "elapsed_ms", "u": "cmd", "y": "meas"}, ts_s=None)
    np.testing.assert_allclose(d2.delta_t_c, y)
    assert d2.ts_s == pytest.approx(1e-3)  # the unit comes from the name's suffix
    d3 = sid.read_csv(p2, columns={"t": "elapsed_ms", "u": "cmd", "y_abs": "meas"})
    np.testing.assert_allclose(d3.delta_t_c, y - 37.0)
    p4 = tmp_path / "trace4.csv"
    p4.write_text("elapsed,cmd,meas\n" + "".join(f"{a},{b},{c}\n" for a, b, c in zip(t, u, y)))
    with pytest.raises(sid.DataFormatError, match="trace4.csv: time column 'elapsed' has no unit suffix"):
        sid.read_csv(p4, columns={"t": "elapsed", "u": "cmd", "y": "meas"})
    with pytest.raises(sid.DataFormatError, match="trace2.csv: no column 'power' \\(asked for as u=\\)"):
        sid.read_csv(p2, columns={"t": "elapsed_ms", "u": "power", "y": "meas"})


@pytest.mark.parametrize(
    "body,match",
    [
        ("t_ms,power_mw,delta_t_c\n0,0,0\n1,1\n", "row 3 has 2 values"),
        ("t_ms,power_mw\n0,0\n1,1\n", "no temperature rise"),
        ("t_ms,power_mw,delta_t_c\n0,0,0\n1,abc,1\n", "non-numeric"),
        ("t_ms,power_mw,delta_t_c\n0,0,0\n1,1,1\n3,1,1\n", "non-uniform"),
        ("", "empty file"),
    ],
)
def test_read_csv_errors_name_the_file(tmp_path, body, match):
    p = tmp_path / "broken_17.csv"
    p.write_text(body)
    with pytest.raises(sid.DataFormatError, match=match) as exc:
        sid.read_csv(p)
    assert "broken_17.csv" in str(exc.value)
    assert isinstance(exc.value, ValueError)


@pytest.mark.parametrize(
    "y,u,match",
    [
        (np.ones(50), np.ones(49), "mismatched lengths"),
        (np.arange(15.0), np.r_[np.zeros(5), np.ones(10)], "too short"),
        (np.r_[np.nan, np.arange(49.0)], np.r_[np.zeros(10), np.ones(40)], "non-finite output"),
        (np.arange(50.0), np.zeros(50), "no excitation"),
        (np.arange(50.0), np.full(50, 3.0), "constant"),
        (np.zeros(50), np.r_[np.zeros(10), np.ones(40)], "output is constant"),
    ],
)
def test_fit_rejects_bad_records(y, u, match):
    with pytest.raises(sid.IdentificationError, match=match) as exc:
        sid.fit(y, u, "bj", ts=1e-3, name="site_x.csv")
    assert str(exc.value).startswith("site_x.csv")


def test_identify_cli(data_dir, tmp_path, capsys):
    ident = _load_tool("identify")
    out = tmp_path / "models.json"
    rc = ident.main([str(data_dir), "--out", str(out), "--no-progress", "--plots", str(tmp_path / "figs")])
    assert rc == 0
    doc = json.loads(out.read_text())
    assert len(doc["datasets"]) == 12
    d = doc["datasets"][0]
    assert d["chosen"] in ("arx", "oe", "armax", "bj")
    for st in ("arx", "oe", "armax", "bj"):
        assert {"tau_ms", "kappa", "bfr", "A", "B", "C", "D", "F", "nk"} <= set(d["models"][st])
    assert {"slope_per_s", "intercept", "band"} <= set(doc["correlation"])
    assert "bfr" in doc["summary"]
    text = capsys.readouterr().out
    assert "paper" in text and "91.76" in text
    for f in ("fig3_data.png", "fig4_validation.png", "fig5_correlation.png"):
        assert (tmp_path / "figs" / f).stat().st_size > 1000


def test_identify_cli_exit_codes(data_dir, tmp_path):
    ident = _load_tool("identify")
    mixed = tmp_path / "mixed"
    mixed.mkdir()
    for p in sorted(data_dir.glob("site_*.csv"))[:3]:
        (mixed / p.name).write_text(p.read_text())
    (mixed / "zz_bad.csv").write_text("t_ms,power_mw,delta_t_c\n" + "".join(f"{k},0,{k}\n" for k in range(50)))
    out = tmp_path / "m.json"
    assert ident.main([str(mixed), "--out", str(out), "--no-progress", "--select", "bj"]) == 1
    doc = json.loads(out.read_text())
    assert "zz_bad.csv" in doc["failed"] and "no excitation" in doc["failed"]["zz_bad.csv"]["*"]
    empty = tmp_path / "empty"
    empty.mkdir()
    assert ident.main([str(empty), "--out", str(out), "--no-progress"]) == 2
    assert ident.main([str(tmp_path / "missing"), "--out", str(out)]) == 2
    with pytest.raises(SystemExit) as exc:
        ident.main([str(mixed), "--structures", "foo"])
    assert exc.value.code == 2


def test_reads_the_traces_of_shot_py_and_recovers_the_site(tmp_path):
    """A trace as tools/shot.py writes it (calibration rows with empty temperature)."""
    import retherm as rt
    from retherm.trace_io import write_trace_csv

    r = rt.SimulateShot(
        rt.EngineConfig.Paper(),
        rt.ThermalSiteParams(20.0, 0.7, 20.0),
        rt.OaProbeParams(),
        rt.ShotRequest(1, 40.0, 120.0),
    )
    path = write_trace_csv(tmp_path / "shot.csv", r.record.trace)
    text = path.read_text().replace("\n-2,,0,", "\n-2,,0.00,")  # a lab tool's way of writing zero
    path.write_text(text)
    d = sid.read_csv(path)
    assert d.ts_s == pytest.approx(1e-3)
    assert d.n_samples == 121  # the calibration rows are dropped, the loop and the DONE row kept
    m = sid.fit(d.delta_t_c, d.power_mw, "oe", nb=2, nf=1, nk=1, ts=d.ts_s)
    # exact up to the trace's precision (float32 in the engine, 6 digits in the CSV)
    assert m.tau_ms == pytest.approx(20.0, rel=1e-4)
    assert m.kappa == pytest.approx(0.7, rel=1e-4)


def _usage_error(ident, argv, capsys) -> str:
    """identify's message for a command line it refuses as bad usage (exit 2)."""
    with pytest.raises(SystemExit) as exc:
        ident.main(argv)
    assert exc.value.code == 2
    return capsys.readouterr().err


def test_identify_refuses_outputs_that_would_lose_data_before_fitting(data_dir, tmp_path, capsys):
    ident = _load_tool("identify")
    site = sorted(data_dir.glob("site_*.csv"))[0]
    before = site.read_text()
    err = _usage_error(ident, [str(data_dir), "--out", str(site), "--no-progress"], capsys)
    assert "is one of the input data sets" in err and site.read_text() == before
    notes = tmp_path / "notes.json"
    notes.write_text('{"mine": 1}')
    err = _usage_error(ident, [str(data_dir), "--out", str(notes), "--no-progress"], capsys)
    assert "not a models file identify wrote" in err and notes.read_text() == '{"mine": 1}'
    assert "is a directory" in _usage_error(ident, [str(data_dir), "--out", str(tmp_path)], capsys)
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    err = _usage_error(ident, [str(data_dir), "--out", str(tmp_path / "m.json"), "--plots", str(a_file)], capsys)
    assert "--plots" in err and "not a directory" in err
    assert "cannot be created" in _usage_error(ident, [str(data_dir), "--out", str(a_file / "m.json")], capsys)
    for bad in ("nan", "-1"):
        assert "--max-tau-rel-std" in _usage_error(ident, [str(data_dir), "--max-tau-rel-std", bad], capsys)
    assert "--pattern" in _usage_error(ident, [str(data_dir), "--pattern", "/etc/*"], capsys)
    # A models file identify wrote is replaced by a rerun (nothing is lost that the rerun does not give back),
    # through a temporary file that does not stay behind.
    out = tmp_path / "models.json"
    out.touch()  # an empty file (e.g. a NamedTemporaryFile) holds nothing to lose
    assert ident.main([str(data_dir), "--out", str(out), "--no-progress", "--structures", "arx"]) == 0
    assert ident.main([str(data_dir), "--out", str(out), "--no-progress", "--structures", "arx"]) == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file", "models.json", "notes.json"]


def test_a_csv_cell_beyond_the_field_limit_skips_that_file_only(data_dir, tmp_path):
    d = tmp_path / "big"
    d.mkdir()
    (d / "a_huge.csv").write_text("t_ms,power_mw,delta_t_c\n0,0," + "1" * 200_000 + "\n")
    (d / sorted(data_dir.glob("site_*.csv"))[0].name).write_text(sorted(data_dir.glob("site_*.csv"))[0].read_text())
    datasets, errors = sid.read_directory(d)
    assert len(datasets) == 1 and "a_huge.csv" in errors and "cannot read file" in errors["a_huge.csv"]


def test_gen_data_refuses_bad_options_and_never_mixes_two_generations(tmp_path, capsys):
    gen = _load_tool("gen_data")
    out = tmp_path / "sets"
    for bad, message in ((["--seed", "-1"], "--seed -1: must be"), (["--noise-std", "nan"], "--noise-std nan: must")):
        assert message in _usage_error(gen, ["--sets", "2", "--out", str(out), *bad], capsys)
    assert not out.exists()
    assert gen.main(["--sets", "5", "--seed", "1", "--out", str(out)]) == 0
    first = (out / "site_0000.csv").read_text()
    err = _usage_error(gen, ["--sets", "2", "--seed", "7", "--out", str(out)], capsys)
    assert "holds an earlier generation (6 files)" in err and (out / "site_0000.csv").read_text() == first
    assert gen.main(["--sets", "2", "--seed", "7", "--out", str(out), "--replace"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["site_0000.csv", "site_0001.csv", "truth.csv"]
    assert (out / "site_0000.csv").read_text() != first
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    assert "is not a directory" in _usage_error(gen, ["--sets", "2", "--out", str(a_file)], capsys)
