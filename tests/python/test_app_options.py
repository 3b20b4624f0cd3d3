"""The command lines of retherm-engine and retherm-plant: every floating-point
option refuses NaN, +-inf and values outside its range with exit status 2 and a
message naming the option (CLI11's Range let NaN through: NaN compares false),
an unsigned option refuses a sign, and the engine's --check refuses what the
run would refuse (the LCM URL, a directory as config).

The lists below are every floating-point option of the two apps, and
test_the_lists_are_every_float_option_of_the_apps holds them to the apps'
--help: a new one belongs here."""

from __future__ import annotations

import re
import subprocess

import pytest
from conftest import random_lcm_url

PAPER = "config/paper_pid.toml"

# (option, lowest, highest): the range the command line itself checks.
ENGINE_FLOAT_OPTIONS = [
    ("--status-hz", 0.1, 100.0),
    ("--telemetry-hz", 1.0, 1000.0),
    ("--run-s", 0.0, 1e7),
    ("--lock-slack-us", 20.0, 900.0),
]
PLANT_FLOAT_OPTIONS = [
    ("--rate-hz", 100.0, 20000.0),
    ("--run-s", 0.0, 1e7),
    ("--inject-at-ms", 0.0, 1e6),
    ("--inject-resume-ms", 0.0, 1e6),
    ("--actuation-delay-us", 0.0, 1e5),
    ("--actuation-jitter-us", 0.0, 1e5),
    ("--probe-latency-us", 0.0, 1e5),
    ("--interlock-hz", 1.0, 3000.0),
    ("--key-on-after-ms", 0.0, 1e7),
    ("--release-foot-at-ms", 0.0, 1e7),
    ("--press-estop-at-ms", 0.0, 1e7),
    ("--key-off-at-ms", 0.0, 1e7),
    ("--interlock-silent-at-ms", 0.0, 1e7),
]
# (option, field, a value outside the field's range, the range as the core
# writes it): the plant's model options, whose range the core's validation of
# the field gives.
PLANT_MODEL_OPTIONS = [
    ("--tau-ms", "site.tau_ms", 0.05, "[0.1, 10000]"),
    ("--kappa", "site.kappa_c_per_mw", 0.0, "(0, 100]"),
    ("--room-c", "site.start_temperature_c", 61.0, "[-10, 60]"),
    ("--noise-c", "probe.noise_c", 21.0, "[0, 20]"),
    ("--energy-jitter", "probe.energy_jitter_rel", 0.3, "[0, 0.3)"),
    ("--pulse-energy-uj", "probe.pulse_energy_uj", -1.0, "(0, 1000000]"),
    ("--site-scale", "probe.site_scale", 0.0, "(0, 1e+12]"),
    ("--aom-full-mw", "aom.power_full_drive_mw", 20000.0, "(0, 10000]"),
    ("--watchdog-ms", "laser.watchdog_ms", 0.4, "[0.5, 1000]"),
    ("--slow-mode-fraction", "deviation.slow_mode_fraction", 1.0, "[0, 1)"),
    ("--slow-mode-tau-factor", "deviation.slow_mode_tau_factor", 0.5, "[1, 1000]"),
    ("--power-scale", "deviation.power_scale", 0.0, "(0, 10]"),
    ("--kappa-drift-rel", "deviation.kappa_drift_rel", -0.95, "[-0.9, 10]"),
    ("--drift-over-s", "deviation.drift_over_s", 0.0, "(0, 10000]"),
]
NON_FINITE = ["nan", "NaN", "-nan", "inf", "-inf", "infinity"]


# Values are passed as --option=value: "--status-hz -inf" would read -inf as
# a cluster of short flags.


def fmt(v: float) -> str:
    return f"{v:.10g}"


def engine(build_dir, *args: str) -> subprocess.CompletedProcess:
    # Not --check: the run itself must refuse it too (--no-realtime and a test
    # URL, should it start; the timeout ends one that would never stop).
    argv = [build_dir / "retherm-engine", "--config", PAPER, "--no-realtime", "--lcm-url", random_lcm_url(), *args]
    return subprocess.run(argv, capture_output=True, text=True, timeout=10)


def engine_check(build_dir, *args: str) -> subprocess.CompletedProcess:
    argv = [build_dir / "retherm-engine", "--config", PAPER, "--check", *args]
    return subprocess.run(argv, capture_output=True, text=True, timeout=10)


def plant(build_dir, *args: str) -> subprocess.CompletedProcess:
    argv = [build_dir / "retherm-plant", "--no-realtime", "--lcm-url", random_lcm_url(), *args]
    return subprocess.run(argv, capture_output=True, text=True, timeout=10)


def bad_values(lo: float, hi: float) -> list[str]:
    below = lo - max(abs(lo), 1.0) * 0.5
    return [*NON_FINITE, fmt(below), fmt(hi * 2 if hi > 0 else hi + 1), "1e400", "x"]


def cases(options):
    return [pytest.param(name, lo, hi, v, id=f"{name}={v}") for name, lo, hi in options for v in bad_values(lo, hi)]


def expect_refused(r: subprocess.CompletedProcess, option: str, value: str, rule: str | None = None) -> None:
    assert r.returncode == 2, (option, value, r.returncode, r.stdout, r.stderr)
    assert f"{option}: " in r.stderr, r.stderr
    assert value in r.stderr, r.stderr
    if rule is not None:
        assert rule in r.stderr, r.stderr


@pytest.mark.parametrize(
    ("exe", "listed"),
    [
        ("retherm-engine", {o[0]: f"finite in [{fmt(o[1])}, {fmt(o[2])}]" for o in ENGINE_FLOAT_OPTIONS}),
        (
            "retherm-plant",
            {
                **{o[0]: f"finite in [{fmt(o[1])}, {fmt(o[2])}]" for o in PLANT_FLOAT_OPTIONS},
                **{o[0]: "finite" for o in PLANT_MODEL_OPTIONS},
            },
        ),
    ],
)
def test_the_lists_are_every_float_option_of_the_apps(build_dir, exe, listed):
    # --help shows each option's type and its check: "--status-hz FLOAT:finite in [0.1, 100]=10".
    r = subprocess.run([build_dir / exe, "--help"], capture_output=True, text=True, timeout=10)
    assert r.returncode == 0, r.stderr
    shown = dict(re.findall(r"^\s+(--[\w-]+) FLOAT:([^=\n]*?)(?:=\S*)?(?:\s{2,}.*)?$", r.stdout, re.MULTILINE))
    assert shown == listed, r.stdout


@pytest.mark.parametrize(("option", "lo", "hi", "value"), cases(ENGINE_FLOAT_OPTIONS))
def test_engine_refuses_a_bad_float_option_in_check_and_run(build_dir, option, lo, hi, value):
    rule = f"[{fmt(lo)}, {fmt(hi)}]"
    expect_refused(engine_check(build_dir, f"{option}={value}"), option, value, rule)
    expect_refused(engine(build_dir, f"{option}={value}"), option, value, rule)


@pytest.mark.parametrize(("option", "lo", "hi", "value"), cases(PLANT_FLOAT_OPTIONS))
def test_plant_refuses_a_bad_float_option(build_dir, option, lo, hi, value):
    expect_refused(plant(build_dir, f"{option}={value}"), option, value, f"[{fmt(lo)}, {fmt(hi)}]")


@pytest.mark.parametrize(("option", "field", "outside", "rule"), PLANT_MODEL_OPTIONS)
@pytest.mark.parametrize("value", [*NON_FINITE, "x"])
def test_plant_refuses_a_non_finite_model_option(build_dir, option, field, outside, rule, value):
    expect_refused(plant(build_dir, f"{option}={value}"), option, value, "finite number")


@pytest.mark.parametrize(("option", "field", "outside", "rule"), PLANT_MODEL_OPTIONS)
def test_plant_refuses_a_model_option_outside_its_fields_range(build_dir, option, field, outside, rule):
    r = plant(build_dir, f"{option}={fmt(outside)}")
    expect_refused(r, option, fmt(outside), f"{field} = {fmt(outside)} is invalid: must be in {rule}")


@pytest.mark.parametrize(("option", "lo", "hi"), ENGINE_FLOAT_OPTIONS)
def test_engine_check_accepts_each_float_option_at_its_bounds(build_dir, option, lo, hi):
    for v in (lo, hi):
        r = engine_check(build_dir, f"{option}={fmt(v)}")
        assert r.returncode == 0, (option, v, r.stderr)
        assert "config OK" in r.stdout


@pytest.mark.parametrize(("option", "lo", "hi"), [o for o in PLANT_FLOAT_OPTIONS if o[0] != "--run-s"])
def test_plant_runs_with_each_float_option_at_its_bounds(build_dir, option, lo, hi):
    for v in (lo, hi):
        r = plant(build_dir, "--run-s", "0.2", f"{option}={fmt(v)}")
        assert r.returncode == 0, (option, v, r.stderr)
        assert "stopped after" in r.stdout


@pytest.mark.parametrize("value", ["-1", "-0", "+1", "1.5", "nan"])
def test_plant_refuses_a_seed_that_is_not_an_unsigned_integer(build_dir, value):
    expect_refused(plant(build_dir, f"--seed={value}"), "--seed", value)


def test_plant_accepts_the_largest_seed(build_dir):
    r = plant(build_dir, "--run-s", "0.1", "--seed", str(2**64 - 1))
    assert r.returncode == 0, r.stderr


@pytest.mark.parametrize("url", ["udpm://8.8.8.8:7667?ttl=1", "udpm://239.255.76.67:7667?ttl=1", "memq://"])
def test_engine_check_refuses_a_url_the_run_would_refuse(build_dir, url):
    r = engine_check(build_dir, f"--lcm-url={url}")
    expect_refused(r, "--lcm-url", url)
    assert "config OK" not in r.stdout


def test_engine_check_names_a_directory_given_as_config(build_dir, tmp_path):
    r = subprocess.run(
        [build_dir / "retherm-engine", "--config", tmp_path, "--check"], capture_output=True, text=True, timeout=10
    )
    assert r.returncode == 2
    assert f"{tmp_path}: is a directory, not a config file" in r.stderr
