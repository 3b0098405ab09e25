"""The turret console and the results browser, driven in headless Chromium (Playwright).

Each test starts the real command (``python -m catmouse.turret console`` or ``python -m
benchmarks.report --serve``) as a subprocess and clicks its page. Chromium is Debian's
``chromium`` (``apt-get install chromium``), ``$CATMOUSE_CHROMIUM``, or Playwright's own
(``playwright install chromium``). Without one the tests skip, unless
``CATMOUSE_BROWSER_TESTS=require`` (set by ``.ci/run``), where they fail. Screenshots go to
``$CATMOUSE_SCREENSHOTS`` (``docs`` for the committed ones) or the test's temporary folder.
"""

import json
import math
import os
import re
import shutil
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

import numpy as np
import pytest

from benchmarks.turret_attack import still_cat_log, stop_process

ROOT = Path(__file__).resolve().parents[1]
REQUIRED = os.environ.get("CATMOUSE_BROWSER_TESTS") == "require"


def _unavailable(why: str):
    if REQUIRED:
        pytest.fail(f"browser tests required (CATMOUSE_BROWSER_TESTS=require) but {why}")
    pytest.skip(why)


def _chromium() -> str | None:
    if os.environ.get("CATMOUSE_CHROMIUM"):
        return os.environ["CATMOUSE_CHROMIUM"]
    for name in ("chromium", "chromium-browser", "google-chrome"):
        if shutil.which(name):
            return shutil.which(name)
    return None  # Playwright's own, if `playwright install chromium` was run


@pytest.fixture(scope="module")
def browser():
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        _unavailable("playwright is not installed (pip install -e '.[dev]')")
    pw = sync_playwright().start()
    try:
        b = pw.chromium.launch(executable_path=_chromium(), headless=True)
    except Exception as e:
        pw.stop()
        _unavailable(f"no Chromium to drive ({str(e).splitlines()[0]}); apt-get install chromium")
    yield b
    b.close()
    pw.stop()


def _shots(tmp_path) -> Path:
    d = Path(os.environ.get("CATMOUSE_SCREENSHOTS") or tmp_path)
    d.mkdir(parents=True, exist_ok=True)
    return d


class Served:
    """A server command as a subprocess; its URL (and token) read from what it prints."""

    def __init__(self, args, tmp_path, name):
        self.out = tmp_path / f"{name}.out"
        self.proc = subprocess.Popen([sys.executable, "-m", *args], cwd=ROOT, stdout=self.out.open("w"),
                                     stderr=subprocess.STDOUT, env={**os.environ, "PYTHONUNBUFFERED": "1"})
        end = time.monotonic() + 60
        while True:
            text = self.out.read_text()
            m = re.search(r"(http://\S+)", text)
            if m:
                self.url = m.group(1)
                t = re.search(r"token: (\S+)", text)
                self.token = t.group(1) if t else None
                break
            if self.proc.poll() is not None or time.monotonic() > end:
                self.close()
                raise AssertionError(f"{' '.join(args)} did not start:\n{text}")
            time.sleep(0.1)

    def close(self):
        return stop_process(self.proc)


def _console(tmp_path, *extra, cat_source="sim", policy="builtin:keep_away"):
    return Served(["catmouse.turret", "console", "--policy", policy, "--backend", "sim", "--cat-source",
                   cat_source, "--log", str(tmp_path / "logs"), "--name", "c", "--port", "0",
                   "--calibration-out", str(tmp_path / "cal.json"), *extra], tmp_path, "console")


def _text_is(page, sel, text, timeout=20_000):
    page.wait_for_function("([s, t]) => document.querySelector(s).textContent === t",
                           arg=[sel, text], timeout=timeout)


def test_console_estop_turns_the_laser_off_next_tick_until_reset(browser, tmp_path):
    from catmouse.data.sessionlog import read_session

    srv = _console(tmp_path, "--duration", "120")
    try:
        assert srv.token and srv.url.endswith(f"?token={srv.token}")  # a token on loopback too
        bare = srv.url.split("?")[0]
        try:
            urllib.request.urlopen(urllib.request.Request(bare + "api/start", method="POST", data=b"",
                                                          headers={"Content-Type": "application/json"}),
                                   timeout=10)
            raise AssertionError("a start without the token was accepted on loopback")
        except urllib.error.HTTPError as e:
            assert e.code == 401
        page = browser.new_page(viewport={"width": 1100, "height": 860})
        other = browser.new_page()  # a second page: the same state, pushed to both
        for p in (page, other):
            p.goto(srv.url)
            _text_is(p, "#conn", "live")
            assert "token=" not in p.url  # kept by the page (sessionStorage), out of the address bar
        other.reload()  # and kept across a reload
        _text_is(other, "#conn", "live")
        page.click("#start")
        _text_is(page, "#laser", "ON")
        _text_is(other, "#laser", "ON")
        time.sleep(2.0)  # trails on the map
        page.screenshot(path=str(_shots(tmp_path) / "console.png"), full_page=True)
        other.click("#estop")  # either page can stop it
        for p in (page, other):
            _text_is(p, "#latched", "estop:console", timeout=5_000)
            _text_is(p, "#laser", "OFF", timeout=5_000)
        time.sleep(1.5)
        for p in (page, other):
            assert p.inner_text("#laser") == "OFF" and p.inner_text("#latched") == "estop:console"
            assert p.is_disabled("#start")
        seq = [int(p.evaluate("document.body.dataset.seq")) for p in (page, other)]
        assert abs(seq[0] - seq[1]) < 30  # both follow the same source (within a few pushes)
        page.click("#reset")
        _text_is(page, "#latched", "none")
        _text_is(page, "#laser", "ON")
        time.sleep(0.5)
        page.click("#stop")
        _text_is(page, "#mode", "idle")
        _text_is(other, "#mode", "idle")
    finally:
        assert srv.close() == 0
    log = read_session(tmp_path / "logs" / "c_play1")
    events = {i["reason"]: i["t"] for i in log.meta["interventions"]}
    t_stop, t_reset = events["estop:console"], events["reset"]
    t, laser = log.column("t"), log.column("laser_on")
    after = t > t_stop
    first = int(np.flatnonzero(after)[0])
    period = 1 / 50
    assert laser[first] == 0, "the tick after the e-stop had the laser on"
    assert t[first] - t_stop == pytest.approx(period, abs=0.5 * period) or t[first] - t_stop < 0.25
    held = after & (t <= t_reset)
    assert held.sum() > 50 and (laser[held] == 0).all(), "the laser came on before the reset"
    assert laser[t > t_reset].max() == 1  # the documented reset lets it play again
    assert laser[t < t_stop].mean() > 0.5
    assert log.meta["end_reason"] == "console_stop"


def test_console_calibration_by_clicks_round_trips_to_the_cli_file(browser, tmp_path):
    from catmouse.turret import __main__ as cli
    from catmouse.turret.calibration import save_calibration, simulated_calibration
    from catmouse.turret.console import pairs_csv_path

    cat = still_cat_log(tmp_path / "still_cat", seconds=300.0)
    srv = _console(tmp_path, cat_source=f"replay:{cat}", policy="builtin:still")
    # spread: a fit that passes
    points = [(0.5, 0.5), (3.6, 0.5), (2.0, 1.5), (0.5, 2.7), (3.8, 1.9), (2.9, 2.9)]
    try:
        page = browser.new_page(viewport={"width": 1100, "height": 900})
        page.goto(srv.url)
        _text_is(page, "#conn", "live")
        for x, y in points:
            px, py = page.evaluate("([x, y]) => consoleMap.toClient(x, y)", [x, y])
            page.click("#map", position={"x": px, "y": py})
            mark = [float(page.input_value("#mark-x")), float(page.input_value("#mark-y"))]  # the click, in m
            page.wait_for_function(  # the pushed state: aiming at this click, servos there, laser on
                "(m) => state && state.mode === 'aim' && state.aim_point && state.tick && state.tick.settled"
                " && Math.hypot(state.aim_point[0] - m[0], state.aim_point[1] - m[1]) < 1e-9"
                " && Math.hypot(state.tick.target[0] - m[0], state.tick.target[1] - m[1]) < 1e-9"
                " && state.tick.laser_on", arg=mark, timeout=20_000)
            n = len(page.query_selector_all("#pairs tr"))
            page.click("#record")
            page.wait_for_function("(n) => document.querySelectorAll('#pairs tr').length === n + 1", arg=n)
        page.click("#fit")
        page.wait_for_function("() => document.querySelector('#residual').textContent.startsWith('rms')")
        page.click("#save")
        page.wait_for_function("() => document.querySelector('#saved').textContent.startsWith('saved')")
        page.screenshot(path=str(_shots(tmp_path) / "console_calibration.png"), full_page=True)
        residual = page.inner_text("#residual")
    finally:
        assert srv.close() == 0
    pairs = pairs_csv_path(tmp_path / "cal.json").read_text().splitlines()
    assert pairs[0] == "pan,tilt,x,y" and len(pairs) == 1 + len(points)
    cal = simulated_calibration()
    for row, (x, y) in zip(pairs[1:], points):
        pan, tilt, mx, my = map(float, row.split(","))
        assert math.dist((mx, my), (x, y)) < 0.01  # the clicked point, to the pixel
        want = cal.angles_for(mx, my)
        assert abs(pan - want[0]) < 1e-6 and abs(tilt - want[1]) < 1e-6  # the dot sat there
    guess = tmp_path / "guess.json"
    save_calibration(cal, guess)
    out = tmp_path / "cli.json"
    assert cli.main(["calibrate", str(pairs_csv_path(tmp_path / "cal.json")), "--initial", str(guess),
                     "--out", str(out)]) == 0
    assert out.read_bytes() == (tmp_path / "cal.json").read_bytes()
    rms = json.loads(out.read_text())["fit"]["rms_m"]
    assert rms < 1e-3 and f"rms {rms * 1000:.1f} mm" in residual


def test_console_off_loopback_refuses_requests_without_the_token(browser, tmp_path):
    srv = _console(tmp_path, "--host", "0.0.0.0", "--duration", "30")
    try:
        assert srv.token and f"?token={srv.token}" in srv.url
        local = srv.url.replace("0.0.0.0", "127.0.0.1")
        bare = local.split("?")[0]
        page = browser.new_page()
        page.goto(bare)  # no token in the URL: the page can look but not act
        _text_is(page, "#conn", "live")
        page.click("#start")
        page.wait_for_function("() => document.querySelector('#error').textContent.startsWith('401')")
        page.click("#estop")
        page.wait_for_function("() => document.querySelector('#error').textContent.startsWith('401')")
        assert page.inner_text("#mode") == "idle" and page.inner_text("#latched") == "none"
        req = urllib.request.Request(bare + "api/start", method="POST", data=b"",
                                     headers={"X-Console-Token": srv.token,
                                              "Content-Type": "application/json"})
        assert json.loads(urllib.request.urlopen(req, timeout=10).read())["ok"] is True
        _text_is(page, "#mode", "play")
        page.goto(local)  # with the token: it acts
        _text_is(page, "#conn", "live")
        page.click("#stop")
        _text_is(page, "#mode", "idle")
        # refusals are counted apart, not in the page's event list
        _text_is(page, "#refused", "2 (last: 401 POST /api/estop)")
        assert page.get_attribute("#refused", "title").startswith("refused POST /api/estop from "
                                                                  "127.0.0.1: 401 no token")
        assert "refused" not in page.inner_text("#events")
    finally:
        assert srv.close() == 0
    assert "refused POST /api/start" in srv.out.read_text()  # logged by the server too


def test_results_page_shows_every_run_and_plays_a_replay(browser, tmp_path):
    from PIL import Image

    from benchmarks.browse import tree

    results = ROOT / "results"
    runs = sorted(p.parent.relative_to(results).as_posix() for p in results.glob("*/*/seed_*/config.json"))
    srv = Served(["benchmarks.report", "--serve", "--results", str(results), "--port", "0"], tmp_path,
                 "browse")
    try:
        page = browser.new_page(viewport={"width": 1300, "height": 950})
        page.goto(srv.url)
        page.wait_for_function("() => document.body.dataset.ready === '1'", timeout=60_000)
        shown = sorted(a.get_attribute("data-run") for a in page.query_selector_all("a.run"))
        assert shown == runs and len(runs) > 50
        # a task: the report's table with intervals, its figures
        want = {t["name"]: t for t in tree(results)["tasks"]}["cat_and_mouse-v0"]
        page.click("details.task:has-text('cat_and_mouse-v0') > summary")
        page.wait_for_selector("#task-table")
        rows = page.query_selector_all("#task-table tr")
        assert len(rows) == 1 + len(want["algos"])
        cells = [c.inner_text() for c in rows[1].query_selector_all("td")]
        assert cells[0] == want["algos"][0]["name"] and cells[2] == want["algos"][0]["cells"]["duration (s)"]
        assert "±" in cells[2]
        page.wait_for_function("() => [...document.querySelectorAll('#view img')].every(i => i.complete && "
                               "i.naturalWidth > 0)")
        page.screenshot(path=str(_shots(tmp_path) / "results_task.png"))
        # a run: curves, config, eval, and a replay
        page.click("details.task:has-text('cat_and_mouse-v0') details.algo:has-text('qlearning') > summary")
        page.click("a[data-run='cat_and_mouse-v0/qlearning/seed_0']")
        _text_is(page, "#run-title", "cat_and_mouse-v0/qlearning/seed_0")
        page.wait_for_function("() => document.querySelector('#config').textContent.includes('qlearning')")
        page.wait_for_function("() => document.querySelector('#eval').textContent.includes('duration_s')")
        page.wait_for_function("() => [...document.querySelectorAll('img.curve')].length > 0 && "
                               "[...document.querySelectorAll('img.curve')].every(i => i.complete && "
                               "i.naturalWidth > 0)")
        page.fill("#seconds", "10")
        page.click("#replay")
        page.wait_for_function("() => { const i = document.querySelector('#replay-gif'); "
                               "return i && i.complete && i.naturalWidth > 0; }", timeout=120_000)
        page.screenshot(path=str(_shots(tmp_path) / "results.png"))
        src = page.get_attribute("#replay-gif", "src")
        gif = tmp_path / "replay.gif"
        gif.write_bytes(urllib.request.urlopen(srv.url.rstrip("/") + src, timeout=60).read())
        with Image.open(gif) as im:
            assert im.format == "GIF" and im.n_frames > 20  # it plays: many frames
        # a bad replay request names the field
        try:
            urllib.request.urlopen(srv.url + "api/replay?run=cat_and_mouse-v0/qlearning/seed_0&episode=5000",
                                   timeout=30)
            raise AssertionError("episode=5000 was accepted")
        except urllib.error.HTTPError as e:
            assert e.code == 422 and "episode" in e.read().decode()
    finally:
        srv.close()
    # results/ untouched
    assert not any(results.rglob("*.gif.tmp*")) and not any(results.rglob("episode_*.gif"))
