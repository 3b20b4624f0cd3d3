"""The operator console in a real browser: headless Chromium (Debian's chromium and chromedriver,
driven by Selenium) opens the page that ``tools/launch.py --console`` serves, against the real engine
and plant over LCM (udpm, ttl=0, a test-only group and port).

In order, on one launch and one browser: the page, its script and the API are refused without the
token; with it the page shows the engine live; a shot is drawn as it runs and ends as a row of the
table with the aim, t_rise and overshoot marked; its
CSV downloads and tools/identify.py identifies the plant's site from it; the engine's rejection
reason is shown for an aim out of its range, and the page's own check refuses an aim no engine
takes; ABORT during a shot (the screenshot of the docs is taken just before) latches FAULT
"aborted" with the AOM commands at 0 mW from then on;
RESET asks for a confirmation; an engine that stops answering is shown lost at once, then back.
The interlocks: not required by the launch's config, said so with what the plant's bridge reports; then,
with engine, plant and console of their own on a config that requires them, STANDBY with the E-stop
PRESSED (a shot refused, naming it), and READY with the default switches, a shot the foot switch ends
shown STOPPED (not latched), apart from DONE and FAULT.

Named without _lcm: RUN_SERIAL like the process suites (tests/CMakeLists.txt: label "browser"), but
not rerun by the sanitizer builds, which check the engine's side of this (the telemetry) in
test_telemetry_lcm. RETHERM_CONSOLE_SCREENSHOT=docs/console.png writes the screenshot there too.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import pytest
from conftest import HOST_STALL_FAULTS, REPO, write_test_config
from retherm.aom_command_t import aom_command_t
from retherm.engine_command_t import engine_command_t
from retherm.processes import ProcessGroup
from retherm.recorder import TrafficRecorder, emitted_after, first_off_after
from retherm.transport import EngineClient
from witnessed import measure

pytestmark = pytest.mark.lcm
webdriver = pytest.importorskip("selenium.webdriver", reason="selenium is installed by make setup")
from selenium.common.exceptions import TimeoutException  # noqa: E402
from selenium.webdriver.common.by import By  # noqa: E402
from selenium.webdriver.support.ui import WebDriverWait  # noqa: E402

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
CHROMEDRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
WINDOW = (1400, 1000)
ABORT_SHOT_MS = 3000.0  # the ABORT test's shot: the click (1-1.6 s after its start on a busy VM) lands while it runs
TAU_MS, KAPPA = 20.0, 0.553  # the plant's site
SCREENSHOT_ENV = "RETHERM_CONSOLE_SCREENSHOT"
TEMPERATURE_RGB = (0xD9, 0x2D, 0x20)  # console.css --t, the measured temperature's line
AIM_RGB = (0x12, 0xB7, 0x6A)  # --a, the aim's mark
DOSE_RGB = (0x7A, 0x5A, 0xF8)  # --d, the dose so far on the power panel's right-hand scale
INTERLOCK_CONFIG = "\n[interlock]\nrequired = true\ntimeout_ms = 20.0\narming_delay_ms = 100.0\n"


class Lines:
    """A child's output, read by a thread."""

    def __init__(self, popen: subprocess.Popen):
        self.lines: list[str] = []
        self.thread = threading.Thread(target=lambda: self.lines.extend(popen.stdout), daemon=True)
        self.thread.start()

    def wait_for(self, pattern: str, timeout_s: float) -> re.Match | None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            for line in list(self.lines):
                m = re.search(pattern, line)
                if m:
                    return m
            time.sleep(0.05)
        return None

    def text(self) -> str:
        return "".join(self.lines)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def child_pid(parent: int, exe_name: str) -> int:
    for task in Path(f"/proc/{parent}/task").iterdir():
        for kid in (task / "children").read_text().split():
            if os.path.basename(os.path.realpath(f"/proc/{kid}/exe")) == exe_name:
                return int(kid)
    raise LookupError(f"no child {exe_name} of {parent}")


@pytest.fixture(scope="module")
def launched(build_dir, tmp_path_factory):
    """tools/launch.py --console: engine, plant and console; the URL it printed, the traffic heard."""
    from conftest import random_lcm_url

    d = tmp_path_factory.mktemp("console")
    url = random_lcm_url()
    cfg = write_test_config(d / "config_test.toml")
    # A longer irradiation cap than the shipped 1 s, for the ABORT test's shot: Selenium's click, the page and
    # the console on a busy VM took over 1 s from the shot's start to the ABORT on the bus (CI, 2026-12-21,
    # no host stall seen), and a shot that ended first tests nothing.
    text = cfg.read_text()
    assert "irradiation_max_ms = 1000.0" in text
    cfg.write_text(text.replace("irradiation_max_ms = 1000.0", f"irradiation_max_ms = {ABORT_SHOT_MS:.1f}"))
    argv = [sys.executable, str(REPO / "tools" / "launch.py"), "--config", str(cfg), "--lcm-url", url]
    argv += ["--tau-ms", str(TAU_MS), "--kappa", str(KAPPA), "--console", "--console-port", str(free_port())]
    argv += ["--allow-unfit-host"]  # launch's host check finds a VM without PREEMPT_RT unfit to treat
    t0 = time.monotonic()
    launch = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=d)
    out = Lines(launch)
    try:
        m = out.wait_for(r"launch: console at (http://127\.0\.0\.1:\d+/\?token=[\w-]+)", 30)
        assert m, out.text()
        print(f"launch --console ready in {time.monotonic() - t0:.1f} s")
        yield {"url": m.group(1), "launch": launch, "out": out, "lcm_url": url, "dir": d}
    finally:
        launch.send_signal(signal.SIGINT)
        try:
            launch.wait(timeout=30)
        finally:
            out.thread.join(timeout=10)
            launch.stdout.close()


@pytest.fixture(scope="module")
def browser(launched):
    downloads = launched["dir"] / "downloads"
    downloads.mkdir()
    opts = webdriver.ChromeOptions()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run"):
        opts.add_argument(a)
    opts.add_argument(f"--window-size={WINDOW[0]},{WINDOW[1]}")
    opts.add_argument(f"--user-data-dir={launched['dir'] / 'profile'}")  # a fresh profile
    opts.add_experimental_option(
        "prefs", {"download.default_directory": str(downloads), "download.prompt_for_download": False}
    )
    t0 = time.monotonic()
    driver = webdriver.Chrome(options=opts, service=webdriver.ChromeService(executable_path=CHROMEDRIVER))
    print(f"chromium up in {time.monotonic() - t0:.1f} s")
    driver.downloads = downloads
    try:
        yield driver
    finally:
        driver.quit()


def base(launched) -> str:
    return launched["url"].split("/?")[0]


def text_of(driver, element_id: str) -> str:
    return driver.find_element(By.ID, element_id).text


def wait_text(driver, element_id: str, pattern: str, timeout_s: float = 10.0) -> str:
    """Wait until the element's text matches `pattern`; the text."""
    try:
        WebDriverWait(driver, timeout_s, poll_frequency=0.02).until(
            lambda d: re.search(pattern, text_of(d, element_id))
        )
    except TimeoutException:
        pytest.fail(f"#{element_id} never matched {pattern!r}: {text_of(driver, element_id)!r}")
    return text_of(driver, element_id)


def fill_and_fire(driver, aim_c, duration_ms, max_irradiation_ms=0, dose_target=0) -> None:
    fields = (("aim", aim_c), ("duration", duration_ms), ("max-irradiation", max_irradiation_ms))
    for element_id, value in (*fields, ("dose-target", dose_target)):
        el = driver.find_element(By.ID, element_id)
        el.clear()
        el.send_keys(str(value))
    driver.find_element(By.ID, "fire").click()


def requested_shot(driver) -> int:
    """The id of the shot the page just requested (its message, or already the engine's answer)."""
    msg = wait_text(driver, "form-msg", r"[Ss]hot \d+|Not sent")
    m = re.search(r"[Ss]hot (\d+)", msg)
    assert m, msg
    return int(m.group(1))


def row(driver, shot_id: int, timeout_s: float = 10.0):
    """The table's row of `shot_id` once the engine's result made it (outcome, cells)."""
    sel = f'#shots tr[data-shot-id="{shot_id}"]'
    WebDriverWait(driver, timeout_s, poll_frequency=0.02).until(lambda d: d.find_elements(By.CSS_SELECTOR, sel))
    tr = driver.find_element(By.CSS_SELECTOR, sel)
    return tr.get_attribute("data-outcome"), [td.text for td in tr.find_elements(By.TAG_NAME, "td")]


def canvas(driver) -> dict:
    return driver.execute_script("const c = document.getElementById('plot'); return {...c.dataset};")


def pixels_like(driver, rgb, tolerance=40) -> int:
    """How many pixels of the plot's canvas are of colour `rgb`: what was drawn, not what was meant to be."""
    return driver.execute_script(
        """const [r, g, b, tol] = arguments; const c = document.getElementById('plot');
        const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data; let n = 0;
        for (let i = 0; i < d.length; i += 4)
          if (d[i + 3] > 0 && Math.abs(d[i] - r) + Math.abs(d[i + 1] - g) + Math.abs(d[i + 2] - b) < tol) n++;
        return n;""",
        *rgb,
        tolerance,
    )


def running(driver, shot_id: int, rows: int, timeout_s: float = 10.0) -> dict | None:
    """The plot while shot `shot_id` runs with at least `rows` of its rows drawn; None if the shot
    ended first (its row in the table), e.g. after a host stall."""
    sid, done = str(shot_id), f'#shots tr[data-shot-id="{shot_id}"]'
    seen = {}

    def ready(d):
        c = canvas(d)
        if c["shot"] == sid and c["ended"] == "0" and int(c["points"]) >= rows:
            seen.update(c)
            return True
        return bool(d.find_elements(By.CSS_SELECTOR, done))

    WebDriverWait(driver, timeout_s, poll_frequency=0.02).until(ready)
    return seen or None


def screenshot(driver, path: Path) -> None:
    """A screenshot of the page to `path`, checked to be a PNG of the window that is not blank."""
    from PIL import Image

    driver.save_screenshot(str(path))
    viewport = tuple(driver.execute_script("return [innerWidth * devicePixelRatio, innerHeight * devicePixelRatio]"))
    with Image.open(path) as img:
        assert img.format == "PNG" and img.size == viewport, (img.format, img.size, viewport)
        colours = img.convert("RGB").getcolors(maxcolors=1 << 20)
    assert colours is not None and len(colours) > 100, "a blank screenshot"
    assert max(n for n, _ in colours) < 0.9 * viewport[0] * viewport[1], "a blank screenshot"


def reset_from_the_page(driver) -> None:
    driver.find_element(By.ID, "reset").click()
    driver.find_element(By.ID, "reset-confirm").click()
    wait_text(driver, "state", r"^IDLE$")


def test_without_the_token_the_page_its_script_and_the_api_are_refused(launched, browser):
    b = base(launched)
    for path, status in (("/", 401), ("/static/console.js", 401), ("/api/state", 401), ("/?token=wrong", 403)):
        browser.get(b + path)
        body = browser.find_element(By.TAG_NAME, "body").text
        assert body.startswith(f"{status} "), (path, body)
        assert ("access token required" if status == 401 else "wrong access token") in body
    assert not browser.find_elements(By.ID, "abort")  # no console was served


def test_with_the_token_the_page_shows_the_engine_live(launched, browser):
    browser.get(launched["url"])
    assert browser.current_url == base(launched) + "/", "the token leaves the address bar"
    wait_text(browser, "link", r"^ENGINE CONNECTED$")
    assert wait_text(browser, "state", r"^(IDLE|DONE)$")
    assert text_of(browser, "realtime") in ("yes", "NO")
    assert re.fullmatch(r"\d+ / \d+ / \d+ µs", text_of(browser, "latency")), text_of(browser, "latency")
    assert re.fullmatch(r"\d+", text_of(browser, "missed"))
    rate = wait_text(browser, "oa-rate", r"^\d+ Hz$")
    assert int(rate.split()[0]) > 0
    assert re.fullmatch(r"\d+ \(duplicates \d+, rejected \d+\)", text_of(browser, "oa-lost"))
    assert text_of(browser, "laser") == "0.0 mW (IDLE)"
    assert browser.find_element(By.ID, "abort").is_displayed()


def test_interlocks_the_config_does_not_require_are_said_so_with_what_the_bridge_reports(launched, browser):
    """The launch's config has no [interlock] section: the page never shows READY or STANDBY then (the engine
    fires whatever the switches say), but what the plant's simulated bridge reports (key on, E-stop released,
    foot switch pressed)."""
    wait_text(browser, "link", r"^ENGINE CONNECTED$")
    assert wait_text(browser, "readiness", r"^NOT REQUIRED$")
    why = wait_text(browser, "readiness-why", r"\(the engine would say READY\)$")  # the key arms in 1 s
    assert why.startswith("interlocks not required by the config: they neither hold back nor stop a shot"), why
    assert text_of(browser, "key") == "armed" and text_of(browser, "estop") == "released"
    assert text_of(browser, "foot") == "pressed"
    assert re.fullmatch(r"\d+\.\d ms", text_of(browser, "interlock-age")), text_of(browser, "interlock-age")
    assert browser.find_element(By.ID, "readiness").is_displayed()


def test_a_shot_is_drawn_as_it_runs_and_becomes_a_row_with_its_marks(launched, browser, tmp_path, witness):
    def run(_i):
        fill_and_fire(browser, 40, 600)
        shot_id = requested_shot(browser)
        # during the shot: the trace drawn row by row, at the full 1 kHz
        during = running(browser, shot_id, rows=150)
        drawn = 0
        if during:
            drawn = pixels_like(browser, TEMPERATURE_RGB)
            screenshot(browser, tmp_path / "console.png")
        outcome, cells = row(browser, shot_id)
        return shot_id, during, drawn, outcome, cells

    def safety(a):  # a healthy shot: DONE, or a host stall's fault
        _, _, _, outcome, cells = a
        assert outcome == "DONE" or (outcome == "FAULT" and any(f in cells[11] for f in HOST_STALL_FAULTS)), cells

    def figures(a):  # the page drew the shot while it ran (the browser in time), and it ended DONE
        _, during, _, outcome, cells = a
        assert during, "the shot ended before the page had drawn 150 of its rows"
        assert outcome == "DONE", cells
        return a

    def between(a):
        if a[3] != "DONE":
            reset_from_the_page(browser)

    shot_id, during, drawn, outcome, cells = measure(witness, run, figures, safety, between=between)
    assert during["ended"] == "0" and 150 <= int(during["points"]) < 603, during  # not the end's whole trace
    assert drawn > 200, "no temperature line on the canvas during the shot"

    # the end: the whole trace (3 calibration rows + 601), the aim, t_rise and the overshoot marked
    WebDriverWait(browser, 5).until(lambda d: canvas(d)["ended"] == "1")
    assert int(canvas(browser)["points"]) >= 603
    assert pixels_like(browser, AIM_RGB) > 100, "the aim is not marked"
    assert pixels_like(browser, DOSE_RGB) > 100, "no dose line on the canvas"
    shot_no, _when, out, aim, t_rise, m, m_fit, t_ratio, peak_p, energy, dose, reason, csv = cells
    assert (shot_no, out, aim, reason, csv) == (str(shot_id), "DONE", "40.0", "", "CSV")
    # a fixed-time shot's dose at its end, with the calibration's 1 sd; the plot's title says it too
    assert re.fullmatch(r"[0-9.e+-]+ ± \d+ %", dose), dose
    assert text_of(browser, "plot-title").upper() == f"shot {shot_id} · dose Ω {dose.split(' ')[0]}".upper()
    assert 15.0 < float(t_rise) < 60.0 and 0.0 <= float(m) < 20.0 and 0.0 <= float(m_fit) < 20.0
    assert 95.0 < float(t_ratio) < 105.0 and 0.0 < float(peak_p) <= 120.0 and float(energy) > 0.0
    assert re.fullmatch(rf"Shot {shot_id} DONE: t_rise \d+\.\d ms, M \d+\.\d\d %", text_of(browser, "form-msg"))


def test_a_shots_csv_downloads_and_identify_reads_it(launched, browser, tmp_path, witness):
    """A shot of its own, its CSV downloaded from its row and identified. What the identification gives is a
    figure of the loop's timing (a host stall in the rise biases tau: issue 17's stress run 13 had 22.7 ms
    from a shot of the test before, unwitnessed by this test): measured again only after a witnessed stall."""

    def run(i):
        for old in browser.downloads.glob("shot_*.csv"):
            old.unlink()
        fill_and_fire(browser, 40, 600)
        shot_id = requested_shot(browser)
        outcome, cells = row(browser, shot_id, timeout_s=15.0)
        if outcome != "DONE":
            return shot_id, outcome, cells, None, None
        browser.find_element(By.CSS_SELECTOR, f'#shots tr[data-shot-id="{shot_id}"] a.csv').click()
        end = time.monotonic() + 10
        while time.monotonic() < end and not list(browser.downloads.glob("shot_*.csv")):
            time.sleep(0.05)
        [csv] = list(browser.downloads.glob("shot_*.csv"))
        data = tmp_path / f"a{i}"
        data.mkdir()
        shutil.copyfile(csv, data / csv.name)
        out = data / "models.json"
        r = subprocess.run(
            [sys.executable, str(REPO / "tools" / "identify.py"), str(data), "--out", str(out), "--no-progress"],
            capture_output=True,
            text=True,
            timeout=120,
        )
        return shot_id, outcome, cells, (data / csv.name), (r, out)

    def safety(a):  # a healthy shot: DONE, or a host stall's fault
        _, outcome, cells, _, _ = a
        assert outcome == "DONE" or (outcome == "FAULT" and any(f in cells[11] for f in HOST_STALL_FAULTS)), cells

    def figures(a):  # DONE, the CSV in the table's format, identified, and the plant's site found
        _, outcome, cells, csv, ident = a
        assert outcome == "DONE", cells
        assert csv.read_text().startswith("t_ms,temperature_c,power_mw,state,reference_c")
        assert ident[0].returncode == 0, ident[0].stdout + ident[0].stderr
        [ds] = json.loads(ident[1].read_text())["datasets"]
        model = ds["models"][ds["chosen"]]
        # the plant's site, up to the ~0.1 ms the command takes to reach it (as test_campaign_lcm judges PID shots)
        assert ds["name"] == csv.name and model["tau_ms"] == pytest.approx(TAU_MS, rel=0.10), model
        assert model["kappa"] == pytest.approx(KAPPA, rel=0.05), model

    def between(a):
        if a[1] != "DONE":
            reset_from_the_page(browser)

    measure(witness, run, figures, safety, between=between)


def test_a_dose_guided_shot_from_the_form_ends_at_its_dose_and_the_row_says_so(launched, browser, witness):
    target = 0.1  # about 80 ms held at 50 degC (docs/dose.md), well within the shot's 1000 ms cap

    def run(_i):
        fill_and_fire(browser, 50, 100, max_irradiation_ms=1000, dose_target=target)
        shot_id = requested_shot(browser)
        return shot_id, *row(browser, shot_id, timeout_s=15.0)

    def safety(a):  # a healthy shot: DONE, or a host stall's fault
        _, outcome, cells = a
        assert outcome == "DONE" or (outcome == "FAULT" and any(f in cells[11] for f in HOST_STALL_FAULTS)), cells

    def figures(a):
        _, outcome, cells = a
        assert outcome == "DONE", cells
        return a

    def between(a):
        if a[1] != "DONE":
            reset_from_the_page(browser)

    shot_id, _, cells = measure(witness, run, figures, safety, between=between)
    m = re.fullmatch(r"([0-9.]+) ± \d+ % of 0\.1 \(reached at (\d+) ms\)", cells[10])
    assert m, cells[10]
    # the engine's dose within half a step's increment at the aim's neighbourhood of the target, 3 digits shown
    assert abs(float(m.group(1)) - target) <= 0.01 and 30 <= int(m.group(2)) < 1000, cells[10]
    WebDriverWait(browser, 5).until(lambda d: canvas(d)["ended"] == "1" and canvas(d)["shot"] == str(shot_id))
    assert pixels_like(browser, DOSE_RGB) > 100, "no dose line on the canvas"
    assert text_of(browser, "plot-title").upper() == f"shot {shot_id} · dose Ω {m.group(1)}".upper()


def test_an_aim_out_of_range_shows_the_engines_reason_or_the_pages_own(launched, browser):
    fill_and_fire(browser, 85, 100)  # within the console's bounds, beyond the config's 70 degC
    shot_id = requested_shot(browser)
    msg = wait_text(browser, "form-msg", "rejected")
    assert msg == f"The engine rejected shot {shot_id}: shot.aim_c = 85 is invalid: must be in (20, 70)", msg
    outcome, cells = row(browser, shot_id)
    assert outcome == "REJECTED" and "shot.aim_c = 85 is invalid" in cells[11] and cells[12] == ""
    rows = len(browser.find_elements(By.CSS_SELECTOR, "#shots tbody tr"))
    fill_and_fire(browser, 150, 100)  # no engine treats that: the page says so and sends nothing
    assert text_of(browser, "form-msg") == (
        "aim_c = 150 is out of range: must be in (0, 100) degC (absolute; the config limits it)"
    )
    assert "invalid" in browser.find_element(By.ID, "aim").get_attribute("class")
    time.sleep(0.3)
    assert len(browser.find_elements(By.CSS_SELECTOR, "#shots tbody tr")) == rows


def test_abort_during_a_shot_latches_fault_with_the_laser_off_and_reset_asks_first(
    launched, browser, tmp_path, witness
):
    pictured = []
    with TrafficRecorder(launched["lcm_url"]) as rec:  # the AOM and operator commands, as the bridge hears them

        def run(_i):
            rec.clear()
            fill_and_fire(browser, 45, ABORT_SHOT_MS)
            shot_id = requested_shot(browser)
            t0 = time.monotonic()
            if not running(browser, shot_id, rows=100 if pictured else 600):
                return shot_id, None, row(browser, shot_id), rec.snapshot(), t0
            if not pictured:  # the screenshot of the docs: during a shot, with the shots above in the table
                screenshot(browser, tmp_path / "console.png")
                pictured.append(True)
                if os.environ.get(SCREENSHOT_ENV):
                    shutil.copyfile(tmp_path / "console.png", os.environ[SCREENSHOT_ENV])
            clicked_us = int(time.monotonic() * 1e6)  # CLOCK_MONOTONIC, as the engine's stamps
            browser.find_element(By.ID, "abort").click()  # Selenium's click takes 0.2-0.5 s on a busy VM
            outcome_cells = row(browser, shot_id)
            time.sleep(0.3)  # AOM commands after the end of the shot
            return shot_id, clicked_us, outcome_cells, rec.snapshot(), t0

        def safety(a):
            """Whatever the host did: nothing emitted once the ABORT reached the bus (a shot that ended DONE
            must have ended before it); a fault is latched at 0 mW."""
            _, clicked_us, (outcome, cells), heard, _ = a
            aborts = [u for u, c in heard.commands if c == engine_command_t.COMMAND_ABORT]
            if clicked_us is not None:
                assert aborts, "the click published no ABORT"
                lasing = [u for u, _, _, p, st in heard.aom if p > 0.0]
                # 2 ms for the engine's step to take the command, and the bridge's clock against the recorder's
                assert not lasing or max(lasing) <= aborts[0] + 2000, (
                    f"emission {max(lasing) - aborts[0]} us after the ABORT reached the bus ({outcome}: {cells[11]})"
                )
                # An ABORT heard while the shot was still controlling ends it: never DONE after it.
                controlling = [u for u, _, _, _, st in heard.aom if st == aom_command_t.STATE_CONTROLLING]
                if controlling and aborts[0] + 2000 < max(controlling):
                    assert outcome == "FAULT", (outcome, cells[11], "the ABORT came during the shot")
            if outcome == "FAULT":
                off = first_off_after(heard, 0)
                assert off is not None and emitted_after(heard, off) == 0.0, "not latched at 0 mW"
                assert cells[11] == "aborted: aborted by the operator" or any(
                    f in cells[11] for f in HOST_STALL_FAULTS
                ), cells[11]

        def figures(a):  # the ABORT came during the shot (not after its end) and it ended the shot, in time
            _, clicked_us, (outcome, cells), heard, _ = a
            assert clicked_us is not None, f"the shot ended before the page showed it running: {cells[11]}"
            assert outcome == "FAULT" and cells[11] == "aborted: aborted by the operator", (outcome, cells[11])
            # From the click to the laser off: Selenium's click (0.2-0.5 s on a busy VM), the page, the
            # console's POST and the bus, a figure of the host's timing (the safety, nothing emitted once the
            # ABORT reached the bus, is checked above on every attempt). make stress: 1.04 and 1.23 s in
            # runs the witness saw stall.
            off_us = first_off_after(heard, clicked_us)
            assert off_us is not None, "no AOM command FAULT at 0 mW after the click"
            assert off_us - clicked_us < 1_000_000, f"the laser went off {off_us - clicked_us} us after the click"
            return a

        def between(_a):
            reset_from_the_page(browser)

        shot_id, clicked_us, (outcome, cells), heard, _ = measure(witness, run, figures, safety, between=between)
        wait_text(browser, "state", r"^FAULT$", 5)
        assert text_of(browser, "fault") == "aborted"
        assert text_of(browser, "fault-reason") == "aborted by the operator"
        wait_text(browser, "laser", r"^0\.0 mW \(FAULT\)$")
        time.sleep(0.3)  # AOM commands of the latched fault
        heard = rec.snapshot()

    off_us = first_off_after(heard, clicked_us)
    assert off_us is not None, "no AOM command FAULT at 0 mW after the click"
    assert any(p > 0 for u, _, _, p, _ in heard.aom if clicked_us - 500_000 < u < off_us), "the shot was not lasing"
    assert emitted_after(heard, off_us) == 0.0  # latched: 0 mW in every command since

    # RESET asks first: cancelled, the fault stays; confirmed, the engine is IDLE
    browser.find_element(By.ID, "reset").click()
    assert "aborted by the operator" in text_of(browser, "reset-what")
    browser.find_element(By.ID, "reset-cancel").click()
    time.sleep(0.3)
    assert text_of(browser, "state") == "FAULT"
    reset_from_the_page(browser)
    assert text_of(browser, "fault") == "none"


def test_an_engine_that_stops_answering_is_shown_lost_at_once_then_back(launched, browser):
    engine = child_pid(launched["launch"].pid, "retherm-engine")
    wait_text(browser, "link", r"^ENGINE CONNECTED$")
    stopped = time.monotonic()
    os.kill(engine, signal.SIGSTOP)
    try:
        wait_text(browser, "link", r"^ENGINE LOST$", 5)
        lost_s = time.monotonic() - stopped
        assert text_of(browser, "state") == "ENGINE LOST"  # never a stale IDLE
        assert text_of(browser, "readiness") == "—" and text_of(browser, "estop") == "—"  # nor stale interlocks
        assert text_of(browser, "laser") == "—" and not browser.find_element(By.ID, "fire").is_enabled()
        assert re.search(r"no engine status for \d\.\d s \(limit 0\.5 s\)", text_of(browser, "link-reason"))
    finally:
        os.kill(engine, signal.SIGCONT)
    # 0.5 s of silence (the console's --lost-after-s) and the last status's period (0.1 s), plus the way
    # to the page; a host stall of this VM can add some
    print(f"engine shown lost {lost_s:.2f} s after it stopped")
    assert lost_s < 1.5, lost_s
    wait_text(browser, "link", r"^ENGINE CONNECTED$", 5)
    assert wait_text(browser, "state", r"^(IDLE|DONE)$")


def test_launch_stops_the_console_with_the_engine_and_the_plant(launched, browser):
    launch = launched["launch"]
    launch.send_signal(signal.SIGINT)
    assert launch.wait(timeout=30) == 0, launched["out"].text()
    launched["out"].thread.join(timeout=10)
    assert "launch: stopped console (0), plant (0), engine (0)" in launched["out"].text()
    wait_text(browser, "link", r"^CONSOLE DISCONNECTED$", 5)  # the page knows


# --- a config that requires the interlocks: engine, plant and console of their own, the same browser ----------


@contextmanager
def interlock_console(tmp_path: Path, plant_extra: list[str]):
    """The engine on a config with [interlock] required (INTERLOCK_CONFIG), the plant with `plant_extra` and
    a console, on a URL of their own; the console's URL with its token."""
    from conftest import random_lcm_url
    from retherm.console.access import new_token

    tmp_path.mkdir(parents=True, exist_ok=True)
    cfg = write_test_config(tmp_path / "config_interlock.toml")
    cfg.write_text(cfg.read_text() + INTERLOCK_CONFIG)
    url, port, token = random_lcm_url(), free_port(), new_token()
    with ProcessGroup(tmp_path) as group:
        group.start_engine(cfg, url)
        group.start_plant(TAU_MS, KAPPA, url, extra=plant_extra)
        with EngineClient(url) as client:
            client.wait_for_status(5.0)
        console = group.start_console(url, port, token)
        end = time.monotonic() + 15.0
        while True:
            assert console.popen.poll() is None, (tmp_path / "console.log").read_text()
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=0.2):
                    break
            except OSError:
                assert time.monotonic() < end, "the console did not listen"
                time.sleep(0.1)
        yield f"http://127.0.0.1:{port}/?token={token}"


def test_with_the_e_stop_pressed_the_page_shows_standby_and_the_engine_refuses_a_shot(browser, tmp_path):
    with interlock_console(tmp_path, ["--estop-pressed"]) as url:
        browser.get(url)
        wait_text(browser, "link", r"^ENGINE CONNECTED$")
        assert wait_text(browser, "readiness", r"^STANDBY$")
        assert "STANDBY" in browser.find_element(By.ID, "readiness").get_attribute("class")
        estop = wait_text(browser, "estop", r"^PRESSED$")
        assert estop == "PRESSED" and "alarm" in browser.find_element(By.ID, "estop").get_attribute("class")
        assert wait_text(browser, "key", r"^armed$")  # 100 ms after the first message: the E-stop alone holds it
        assert wait_text(browser, "readiness-why", r"^no shot: E-stop pressed$")
        assert text_of(browser, "foot") == "pressed"
        assert re.fullmatch(r"\d+\.\d ms", text_of(browser, "interlock-age")), text_of(browser, "interlock-age")
        assert all(browser.find_element(By.ID, i).is_displayed() for i in ("readiness", "estop"))

        fill_and_fire(browser, 40, 100)  # the engine refuses it, and the page says why
        shot_id = requested_shot(browser)
        msg = wait_text(browser, "form-msg", "rejected")
        assert msg == f"The engine rejected shot {shot_id}: interlock: the emergency stop is pressed", msg
        outcome, cells = row(browser, shot_id)
        assert outcome == "REJECTED" and cells[2] == "REJECTED", cells
        assert cells[11] == "interlock: the emergency stop is pressed" and cells[12] == "", cells
        assert text_of(browser, "state") == "IDLE" and text_of(browser, "readiness") == "STANDBY"


def test_ready_with_the_default_switches_and_a_shot_the_foot_switch_ends_is_shown_stopped(browser, tmp_path, witness):
    """The plant's default switches (key on, E-stop released, foot switch pressed) make READY once the key has
    armed; the foot switch released 100 ms into the shot ends it STOPPED (not latched: the engine DONE), shown
    as such in the table and the message, distinct from DONE and FAULT. Each attempt has processes of its own:
    the plant releases the foot switch once, after the first shot's start."""

    def run(i):
        with interlock_console(tmp_path / f"a{i}", ["--release-foot-at-ms", "100"]) as url:
            browser.get(url)
            wait_text(browser, "link", r"^ENGINE CONNECTED$")
            ready = {"readiness": wait_text(browser, "readiness", r"^READY$")}
            for element_id in ("readiness-why", "key", "estop", "foot"):
                ready[element_id] = text_of(browser, element_id)
            ready["class"] = browser.find_element(By.ID, "readiness").get_attribute("class")
            t0 = time.monotonic()
            fill_and_fire(browser, 40, 600)
            shot_id = requested_shot(browser)
            outcome, cells = row(browser, shot_id, timeout_s=15.0)
            t1 = time.monotonic()
            after = {"form-msg": wait_text(browser, "form-msg", rf"Shot {shot_id} (STOPPED|ended|DONE)")}
            wait_text(browser, "state", r"^(DONE|FAULT)$")
            if outcome == "STOPPED":
                wait_text(browser, "foot", r"^up$")
            for element_id in ("state", "fault", "readiness", "readiness-why", "foot"):
                after[element_id] = text_of(browser, element_id)
            cls = browser.find_element(By.CSS_SELECTOR, f'#shots tr[data-shot-id="{shot_id}"] td:nth-child(3)')
            after["cell-class"] = cls.get_attribute("class")
        return shot_id, ready, outcome, cells, after, (t0, t1)

    def safety(a):  # stopped by the foot switch as the plan says, or a host stall's fault before it
        _, ready, outcome, cells, after, _ = a
        assert ready == {
            "readiness": "READY",
            "readiness-why": "key armed, E-stop released, foot switch pressed: a shot may start",
            "key": "armed",
            "estop": "released",
            "foot": "pressed",
            "class": "readiness READY",
        }, ready
        assert outcome == "STOPPED" or (outcome == "FAULT" and any(f in cells[11] for f in HOST_STALL_FAULTS)), cells

    def figures(a):  # STOPPED, not a host stall's FAULT before the foot switch came up
        _, _, outcome, cells, _, _ = a
        assert outcome == "STOPPED", cells
        return a

    shot_id, _, outcome, cells, after, _ = measure(witness, run, figures, safety, window=lambda a: a[5])
    assert (cells[0], cells[2], cells[11], cells[12]) == (
        str(shot_id),
        "STOPPED",
        "interlock: foot switch released",
        "CSV",
    )
    assert after["cell-class"] == "STOPPED"  # coloured apart from DONE and FAULT, and said in words
    assert after["form-msg"] == f"Shot {shot_id} STOPPED (laser off, not latched): interlock: foot switch released"
    assert (after["state"], after["fault"]) == ("DONE", "none")  # not latched
    assert after["readiness"] == "READY" and after["foot"] == "up"
    assert after["readiness-why"] == "key armed, E-stop released; the foot switch is up: press it to fire"
