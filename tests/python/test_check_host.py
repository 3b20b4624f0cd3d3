"""retherm-check-host (retherm.host_check): cyclictest's histogram and spikes parsed, the projection's
arithmetic on synthetic stall records, each check on a fake /sys and /proc tree, the command line's usage
errors, one real short run on this host, and retherm-launch refusing an unfit host."""

import json
import math
import random
import resource
import subprocess
import sys
from pathlib import Path

import pytest
from retherm import host_check as hc
from retherm.cli import check_host

REPO = Path(__file__).resolve().parents[2]

# cyclictest -a -t -h 20 --histfile (two threads), trimmed to 20 bins: the shape of the real file
HIST = """# Histogram
000000 000000\t000000
000001 000000\t000000
000002 000003\t000001
000003 000010\t000004
000004 000005\t000010
000005 000000\t000003
000006 000000\t000000
000007 000000\t000000
000008 000000\t000000
000009 000000\t000000
000010 000000\t000000
000011 000000\t000000
000012 000000\t000000
000013 000000\t000000
000014 000000\t000000
000015 000000\t000000
000016 000000\t000000
000017 000000\t000000
000018 000001\t000000
000019 000000\t000000
# Total: 000000020 000000020
# Min Latencies: 00002 00002
# Avg Latencies: 00004 00004
# Max Latencies: 00018 00025
# Histogram Overflows: 00001 00002
# Histogram Overflow at cycle number:
# Thread 0: 00017
# Thread 1: 00003 00009
"""
SPIKES = """# /dev/cpu_dma_latency set to 0us

T: 1 Spike:     142: TS:  36807190053
T: 0 Spike:    2333: TS:  36807788244
spikes = 2
"""


def test_a_cyclictest_histogram_and_its_spikes_are_parsed():
    ct = hc.parse_histogram(HIST)
    assert len(ct.counts) == 20 and ct.counts[3] == 14 and ct.counts[18] == 1
    assert ct.total == [20, 20] and ct.samples == 40
    assert ct.max_us == [18.0, 25.0] and ct.avg_us == [4.0, 4.0] and ct.overflows == [1, 2]
    assert ct.quantile(0.0) == 2.0 and ct.quantile(0.5) == 4.0  # the 20th of 40
    assert ct.quantile(1.0) == 20.0  # in the overflows: the histogram's size
    assert ct.later_than(10) == 1 + 3 and ct.later_than(3) == 15 + 3 + 1 + 3
    assert hc.parse_spikes(SPIKES) == [(1, 142.0, 36807190053.0), (0, 2333.0, 36807788244.0)]


def test_the_poisson_share_and_its_bound():
    assert hc.poisson_share(0.0, 0.2) == 0.0
    assert hc.poisson_share(5.0, 0.2) == pytest.approx(1 - math.exp(-1))
    assert hc.rate_upper95(0, 60.0) == pytest.approx(-math.log(0.05) / 60)  # ~3 / T when nothing was seen
    assert hc.rate_upper95(10, 100.0) == pytest.approx(0.1696, abs=1e-3)  # chi2(0.95, 22) / 2 / T


def test_a_known_stall_rate_projects_its_share():
    # 30 stream gaps of 3 ms every 2 s in 60 s: 0.5 stalls/s; a 200 ms shot faults with 1 - exp(-0.1)
    gaps = [(10.0 + 2.0 * i, 3.0) for i in range(30)] + [(11.0 + 2.0 * i, 1.9) for i in range(29)]  # 1.9: no
    p = hc.project(gaps, [], (10.0, 70.0), 2.0, 5.0, 1.0, 200.0)
    assert p["stalls"] == 30 and p["rate_per_s"] == pytest.approx(0.5)
    assert p["fault_share"] == pytest.approx(1 - math.exp(-0.5 * (0.2 + 0.003)))  # the shot and a stall's length
    assert p["fault_share_windowed"] == pytest.approx(0.1, abs=0.005)  # one shot start in ten holds a stall
    assert p["stalls_by_kind"]["lcm_oa_timeout"] == 30 and p["stalls_by_kind"]["lcm_step_gap"] == 0
    assert p["longest_stall_ms"] == pytest.approx(3.0) and p["mean_stall_ms"] == pytest.approx(3.0)
    assert "1 - exp(-rate * (0.2 s + the stalls' mean length 3.00 ms))" in p["method"]
    # a stall of 1 s: every shot that overlaps it faults, on the record and in the projection
    long = hc.project([(20.0, 1000.0)], [], (10.0, 70.0), 2.0, 5.0, 1.0, 200.0)
    assert long["fault_share_windowed"] == pytest.approx(1.2 / 59.8)
    assert long["fault_share"] == pytest.approx(1 - math.exp(-(1 / 60) * 1.2))


def test_a_poisson_record_of_a_known_rate_gives_the_known_share_on_the_record_too():
    rng = random.Random(7)
    rate, t, events = 0.8, 0.0, []
    while True:
        t += rng.expovariate(rate)
        if t > 20000.0:
            break
        events.append(t)
    assert hc.windowed_share([(e, e) for e in events], 0.0, 20000.0, 0.2) == pytest.approx(
        1 - math.exp(-rate * 0.2), rel=0.05
    )


def test_stalls_merge_across_sources_and_limits():
    spikes = [
        (0, 3000.0, 100.0030e6),  # CPU 0 held 3 ms, both CPUs at once: one stall
        (1, 2900.0, 100.0031e6),
        (0, 1500.0, 200.0e6),  # shorter than the OA timeout: none
        (1, 4500.0, 300.0e6),  # longer than the step gap less the period (4 ms): a deadline too
    ]
    gaps = [(100.001, 2.5)]  # the stream's silence in the same stall
    found = hc.stalls(gaps, spikes, 2.0, 5.0, 1.0)
    assert len(found) == 2
    assert found[0].sources == {"lcm_oa_timeout", "cyclictest_oa_timeout"}
    assert found[1].sources == {"cyclictest_oa_timeout", "cyclictest_step_gap"}
    assert found[1].length_ms == pytest.approx(4.5)


def test_the_stream_record_counts_lost_duplicated_and_gaps():
    ms = 1_000_000
    rec = hc.StreamRecord(
        [0, 1, 1, 3, 4], [0, ms, ms, 3 * ms, 4 * ms], [50_000, ms + 60_000, ms + 70_000, 9 * ms, 9 * ms + 1], 5
    )
    s = rec.summary()
    assert (s["sent"], s["received"], s["lost"], s["duplicates"]) == (5, 5, 1, 1)
    assert s["latency_us"]["p50"] == pytest.approx(70.0) and s["latency_us"]["max"] == pytest.approx(6000.0)
    assert s["gap_ms"]["max"] == pytest.approx(7.93)
    assert rec.gaps()[0] == (pytest.approx(50e-6), pytest.approx(1.01))


def _tree(root: Path, files: dict) -> Path:
    for rel, text in files.items():
        p = root / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text + "\n")
    return root


def test_preempt_rt_from_sys_or_uname(tmp_path):
    assert hc.check_preempt_rt(_tree(tmp_path / "a", {"sys/kernel/realtime": "1"}), "#1 SMP").status == "ok"
    assert hc.check_preempt_rt(tmp_path / "b", "#1 SMP PREEMPT_RT Debian 6.1.0").status == "ok"
    c = hc.check_preempt_rt(tmp_path / "c", "#1 SMP PREEMPT_DYNAMIC")
    assert c.status == "fail" and "not a PREEMPT_RT kernel" in c.reason and "PREEMPT_DYNAMIC" in c.reason


def test_isolation_governor_smt_and_throttling_on_fake_trees(tmp_path):
    cpu = "sys/devices/system/cpu"
    iso = _tree(tmp_path / "iso", {f"{cpu}/isolated": "1", f"{cpu}/nohz_full": "1"})
    assert hc.check_isolation(iso).status == "ok" and "isolated CPUs 1" in hc.check_isolation(iso).reason
    assert hc.check_isolation(_tree(tmp_path / "none", {f"{cpu}/isolated": ""})).status == "warn"
    gov = {f"{cpu}/cpu{i}/cpufreq/scaling_governor": "performance" for i in range(4)}
    assert hc.check_governor(_tree(tmp_path / "perf", gov)).status == "ok"
    slow = hc.check_governor(_tree(tmp_path / "slow", gov | {f"{cpu}/cpu2/cpufreq/scaling_governor": "powersave"}))
    assert slow.status == "fail" and "cpu2 powersave" in slow.reason
    vm = hc.check_governor(_tree(tmp_path / "vm", {f"{cpu}/cpu0/topology/core_id": "0"}))
    assert vm.status == "warn" and "a VM" in vm.reason
    assert hc.check_smt(_tree(tmp_path / "smt1", {f"{cpu}/smt/active": "1"})).status == "warn"
    assert hc.check_smt(_tree(tmp_path / "smt0", {f"{cpu}/smt/active": "0"})).status == "ok"
    rt = "proc/sys/kernel/sched_rt_runtime_us"
    assert hc.check_rt_throttling(_tree(tmp_path / "off", {rt: "-1"})).reason.startswith("RT throttling off")
    on = hc.check_rt_throttling(_tree(tmp_path / "on", {rt: "950000"}))
    assert on.status == "ok" and on.reason.startswith("note: RT throttling on (sched_rt_runtime_us 950000")
    assert hc.check_rt_throttling(tmp_path / "missing").status == "warn"


def test_the_limits_of_a_non_root_engine():
    inf = resource.RLIM_INFINITY
    assert [c.status for c in hc.check_limits(0, 0, 8 << 20)] == ["ok", "ok"]  # root: whatever the limits
    assert "root" in hc.check_limits(0, 0, 8 << 20)[0].reason
    rt, mem = hc.check_limits(1000, 0, 8 << 20)
    assert rt.status == "fail" and "ulimit -r is 0 < 80" in rt.reason
    assert mem.status == "fail" and "ulimit -l is 8192 kB" in mem.reason
    assert [c.status for c in hc.check_limits(1000, 95, inf)] == ["ok", "ok"]
    assert [c.status for c in hc.check_limits(1000, 99, 1 << 30)] == ["ok", "warn"]
    assert hc.check_limits(1000, 50, inf, priority=50)[0].status == "ok"


def test_the_multicast_route(tmp_path):
    g = "239.255.76.67"
    assert hc.check_multicast_route(g, tmp_path, f"multicast {g} dev lo table local src 127.0.0.1\n").status == "ok"
    eth = hc.check_multicast_route(g, tmp_path, f"multicast {g} dev eth0 src 192.0.2.2 uid 0\n")
    assert eth.status == "warn" and "via eth0, not lo" in eth.reason
    assert hc.check_multicast_route(g, tmp_path, "").status == "fail"  # ip found no route
    head = "Iface\tDestination\tGateway\tFlags\tRefCnt\tUse\tMetric\tMask\tMTU\tWindow\tIRTT\n"
    default = "eth0\t00000000\t0102000A\t0003\t0\t0\t0\t00000000\t0\t0\t0\n"
    mcast_lo = "lo\t000000E0\t00000000\t0001\t0\t0\t0\t000000F0\t0\t0\t0\n"  # 224.0.0.0/4 on lo
    routes = _tree(tmp_path / "r", {"proc/net/route": head + default + mcast_lo})
    assert hc.check_multicast_route(g, routes, None).status == "ok"  # no `ip`: the most specific route
    only_default = _tree(tmp_path / "d", {"proc/net/route": head + default})
    assert hc.check_multicast_route(g, only_default, None).status == "warn"
    assert hc.check_multicast_route(g, _tree(tmp_path / "e", {"proc/net/route": head}), None).status == "fail"


def test_the_verdict():
    checks = [hc.Check("a", "ok", ""), hc.Check("b", "warn", "w")]
    proj = {"fault_share": 0.02, "shot_ms": 200.0, "stalls": 6, "duration_s": 60.0, "longest_stall_ms": 7.0}
    assert hc.verdict(checks, proj | {"fault_share": 0.005}, 0.01)["fit"]
    v = hc.verdict(checks + [hc.Check("c", "fail", "why")], proj, 0.01)
    assert v["verdict"] == "unfit" and v["reasons"][0] == "c: why" and "2.00 % of 200 ms shots" in v["reasons"][1]
    assert v["warnings"] == ["b: w"]


def test_help_and_bad_usage(capsys):
    r = subprocess.run([sys.executable, "tools/check_host.py", "--help"], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0 and "usage:" in r.stdout and "--max-fault-share" in r.stdout
    bad = [
        ["--lcm-url", "udpm://239.255.76.67:7667?ttl=1"],
        ["--lcm-url", "udpm://10.0.0.1:7667?ttl=0"],
        ["--seconds", "0"],
        ["--seconds", "x"],
        ["--shot-ms", "nan"],
        ["--max-fault-share", "2"],
        ["--priority", "100"],
        ["--nope"],
    ]
    for argv in bad:
        with pytest.raises(SystemExit) as e:
            check_host.main(argv)
        assert e.value.code == 2, argv
    assert "ttl" in capsys.readouterr().err
    assert check_host.main(["--cyclictest", "/nonexistent/cyclictest"]) == 2
    assert "cyclictest not found (/nonexistent/cyclictest)" in capsys.readouterr().err


def _realtime_kernel() -> bool:
    return hc.check_preempt_rt().status == "ok"


def test_a_real_short_run_on_this_host(lcm_url):
    argv = [sys.executable, "tools/check_host.py", "--seconds", "2", "--json", "--lcm-url", lcm_url]
    r = subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.stdout.strip(), r.stderr
    report = json.loads(r.stdout)
    checks = {c["name"]: c for c in report["checks"]}
    assert checks["cyclictest"]["status"] == "ok", checks["cyclictest"]
    assert checks["lcm_stream"]["status"] in ("ok", "warn"), checks["lcm_stream"]  # the probe stream flowed
    assert report["measurements"]["lcm_stream"]["received"] > 1000
    assert report["measurements"]["cyclictest"]["threads"] >= 1
    assert report["projection"]["oa_timeout_ms"] == 2.0 and report["projection"]["step_gap_max_ms"] == 5.0
    assert r.returncode == (0 if report["verdict"]["fit"] else 1), r.stderr
    if not _realtime_kernel():  # this VM: unfit, for its kernel at least
        assert r.returncode == 1 and report["verdict"]["verdict"] == "unfit"
        assert any(x.startswith("preempt_rt: not a PREEMPT_RT kernel") for x in report["verdict"]["reasons"])


@pytest.mark.skipif(_realtime_kernel(), reason="the host is PREEMPT_RT: the refusal is for an unfit one")
def test_launch_refuses_an_unfit_host_without_the_flag(lcm_url):
    argv = [sys.executable, "tools/launch.py", "--lcm-url", lcm_url, "--host-check-s", "1", "--run-s", "1"]
    r = subprocess.run(argv, cwd=REPO, capture_output=True, text=True, timeout=60)
    assert r.returncode == 1, r.stdout + r.stderr
    assert "launch: this host is unfit to treat; nothing started" in r.stderr
    assert "preempt_rt: not a PREEMPT_RT kernel" in r.stderr and "--allow-unfit-host" in r.stderr
    assert "running" not in r.stdout
