"""The engine's config loader (the same C++ code through the bindings and the
engine binary's --check): the shipped config, and clear errors naming the field."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest
import retherm as rt

PAPER = Path("config/paper_pid.toml")


def test_shipped_paper_config_has_the_paper_values():
    c = rt.LoadEngineConfigFile(str(PAPER))
    assert c.pid.kp_mw_per_c == 2.0673
    assert c.pid.ti_s == pytest.approx(9.1690e-5 * 60, rel=1e-12)
    assert c.pid.td_s == pytest.approx(-8.3629e-6 * 60, rel=1e-12)
    assert c.pid.integrator == rt.IntegratorForm.kTrapezoidal
    assert c.pid.anti_windup == rt.AntiWindup.kIntegralSumCorrection
    assert list(c.prefilter.num) == [0.0089, 0.0083]
    assert list(c.prefilter.den) == [1.0, -1.777, 0.7943]
    assert c.limits.power_max_mw == 120.0
    assert c.ts_s == 1e-3


def test_to_toml_round_trips():
    c = rt.LoadEngineConfigFile(str(PAPER))
    d = rt.ParseEngineConfig(rt.ToToml(c), "roundtrip")
    assert rt.ToToml(d) == rt.ToToml(c)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("kp_mw_per_c = 2.0673", "kp_mw_per_c = -2.0", r"pid\.kp_mw_per_c = -2 is invalid: must be in \(0, 1000\]"),
        ("ti_s = 0.0055014", "ti_s = nan", r"pid\.ti_s = nan is invalid: must be a finite number"),
        ("power_max_mw = 120.0", "power_max_mw = inf", r"limits\.power_max_mw = inf is invalid"),
        ("power_max_mw = 120.0", "power_max_mw = 200.0", r"aom\.power_full_drive_mw = 150 is invalid: must be >= "),
        ("den = [1.0, -1.7770, 0.7943]", "den = [1.0, -2.5, 1.5]", r"prefilter\.den has a pole on or outside"),
        ('integrator = "trapezoidal"', 'integrator = "tustin"', r'pid\.integrator = "tustin" is invalid: must be one'),
        ("samples = 9", "samples = 9.5", r"calibration\.samples must be an integer"),
        ("samples = 9", "samples = 0", r"calibration\.samples = 0 is invalid"),
        ("oa_timeout_ms = 2.0", "oa_timeout_ms = 2.0\nextra = 1", r"unknown field supervisor\.extra"),
        ("[aom]", "[aomm]", r"unknown section \[aomm\]"),
        ("kp_mw_per_c = 2.0673", "", r"missing field pid\.kp_mw_per_c"),
        ("ts_s = 0.001", "ts_s = 0.001 0.002", r"TOML syntax error"),
        ('anti_windup = "integral_sum_correction"', 'anti_windup = "back_calculation"', r"missing field pid\.tt_s"),
    ],
)
def test_bad_config_gets_a_message_naming_the_field(tmp_path, build_dir, old, new, message):
    text = PAPER.read_text()
    assert old in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace(old, new, 1))
    with pytest.raises(ValueError, match=message):
        rt.LoadEngineConfigFile(str(bad))
    # The engine refuses to start: exit status 2 and the same message.
    r = subprocess.run(
        [build_dir / "retherm-engine", "--config", bad, "--check"], capture_output=True, text=True, timeout=10
    )
    assert r.returncode == 2
    assert str(bad) in r.stderr
    r2 = subprocess.run([build_dir / "retherm-engine", "--config", bad], capture_output=True, text=True, timeout=10)
    assert r2.returncode == 2


def test_check_prints_the_config_with_units(build_dir):
    r = subprocess.run(
        [build_dir / "retherm-engine", "--config", PAPER, "--check"], capture_output=True, text=True, timeout=10
    )
    assert r.returncode == 0, r.stderr
    assert "Kp = 2.0673 mW/degC" in r.stdout
    assert "Ti = 5.5014 ms (9.169e-05 min)" in r.stdout
    assert "P_max = 120 mW" in r.stdout


def test_missing_config_file(build_dir, tmp_path):
    r = subprocess.run(
        [build_dir / "retherm-engine", "--config", tmp_path / "none.toml"], capture_output=True, text=True, timeout=10
    )
    assert r.returncode == 2
    assert "cannot open the config file" in r.stderr


@pytest.mark.parametrize(
    "url",
    [
        "udpm://239.255.76.67:7667",
        "udpm://239.255.76.67:7667?ttl=1",
        "udpm://224.0.0.251:5353?ttl=0",
        "tcpq://127.0.0.1:7700",
        "memq://",
    ],
)
def test_processes_refuse_urls_that_could_leave_the_host(build_dir, url):
    for exe, args in (("retherm-engine", ["--config", PAPER]), ("retherm-plant", [])):
        r = subprocess.run([build_dir / exe, *args, "--lcm-url", url], capture_output=True, text=True, timeout=10)
        assert r.returncode == 2, (exe, url, r.stdout, r.stderr)
        assert "not allowed" in r.stderr or "ttl=0" in r.stderr


def test_plant_refuses_bad_site(build_dir):
    r = subprocess.run([build_dir / "retherm-plant", "--tau-ms", "-3"], capture_output=True, text=True, timeout=10)
    assert r.returncode == 2
    assert "site.tau_ms = -3 is invalid" in r.stderr
