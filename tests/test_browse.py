"""The results browser's requests: paths stay inside the results tree (404) or are malformed
(400), never a 500; replays render in a bounded pool (429 beyond), are cancelled when their client
leaves, and their temporary cache is removed at shutdown; a forged Host or another site's Origin is
refused. A stand-in renderer keeps these fast; one test renders a committed run for real."""

import json
import queue
import shutil
import socket
import threading
import time
import urllib.error
import urllib.request
from contextlib import contextmanager
from pathlib import Path

import pytest

pytest.importorskip("fastapi")
from fastapi.testclient import TestClient  # noqa: E402

from benchmarks.browse import RenderCancelled, make_app, replay_gif  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
COMMITTED = ROOT / "results" / "cat_and_mouse-v0" / "qlearning" / "seed_0"
RUN = "task-v0/algo/seed_0"
GIF = b"GIF89a stand-in"
SECRET = "the content of a file outside the tree"


class StandIn:
    """A renderer that records its calls and, once ``release`` is set, writes a small file; it
    stops with RenderCancelled when cancelled (and by itself after 30 s)."""

    def __init__(self, block=False):
        self.calls, self.started, self.cancelled = [], queue.Queue(), []
        self.release = threading.Event()
        if not block:
            self.release.set()

    def __call__(self, run_dir, out, episode, seconds, cancel):
        self.calls.append((Path(run_dir), episode, seconds))
        self.started.put(episode)
        end = time.monotonic() + 30
        while not self.release.wait(0.01) and time.monotonic() < end:
            if cancel.is_set():
                self.cancelled.append(episode)
                raise RenderCancelled("cancelled")
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_bytes(GIF + bytes([episode]))
        return out


@pytest.fixture
def tree(tmp_path):
    """A results tree with one run folder, a secret file and a run folder outside it, and
    symlinks from inside to both."""
    results = tmp_path / "results"
    run = results / RUN
    run.mkdir(parents=True)
    (run / "config.json").write_text(json.dumps({"run": {"eval_episodes": 3}}))
    (run / "curves.png").write_bytes(b"png")
    (tmp_path / "secret.txt").write_text(SECRET)
    outside = tmp_path / "elsewhere" / "algo" / "seed_0"
    outside.mkdir(parents=True)
    (outside / "config.json").write_text("{}")
    (results / "link.txt").symlink_to(tmp_path / "secret.txt")
    (results / "task-v0" / "linked_run").symlink_to(outside)
    return results


def client(app, **kw):
    return TestClient(app, base_url="http://127.0.0.1:8766", raise_server_exceptions=False, **kw)


def written(root: Path) -> list:
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*")
                  if p.is_file() and not p.is_symlink())


FILES = {  # /files/<this>: the status
    "task-v0/algo/seed_0/curves.png": 200,
    "%2e%2e/secret.txt": 404, "..%2fsecret.txt": 404, "task-v0/%2e%2e/%2e%2e/secret.txt": 404,
    "%2ftmp%2fsecret.txt": 404, "/etc/passwd": 404, "link.txt": 404, "task-v0/linked_run/config.json": 404,
    "task-v0": 404, "missing.png": 404,
    "a%00b": 400, "%00": 400, "a%09b": 400,
    "a%0ab": 404,  # a newline: Starlette's route pattern does not match it (its own 404)
    "x" * 5000: 400, "a/" * 600: 400, "%e2%80%8f" * 2000: 400,
}


@pytest.mark.parametrize("rel,status", FILES.items(), ids=[k[:40] for k in FILES])
def test_files_stay_inside_the_results_tree(tree, tmp_path, rel, status):
    with client(make_app(tree, tmp_path / "cache")) as c:
        r = c.get("/files/" + rel)
    assert r.status_code == status, r.text
    if status == 200:
        assert r.content == b"png"
    else:
        assert SECRET not in r.text
        assert r.json()["detail"] == "Not Found" if "%0a" in rel else r.json()["detail"]["field"] == "path"


def bad_runs(tree: Path) -> dict:
    """``run=`` values (sent percent-encoded as any client would): the status each gets."""
    return {
        "../elsewhere/algo/seed_0": 404, "task-v0/../../elsewhere/algo/seed_0": 404,
        str(tree / RUN): 404,  # absolute, though inside the tree: it once wrote the GIF into results/
        str(tree.parent / "elsewhere" / "algo" / "seed_0"): 404,
        "task-v0/linked_run": 404, "task-v0/algo": 404, "": 404, "nope/x/seed_0": 404,
        "task-v0\x00/algo/seed_0": 400, "\n": 400, "a" * 5000: 400,
    }


def test_replay_of_a_bad_run_path_is_a_4xx_and_renders_nothing(tree, tmp_path):
    render = StandIn()
    cache = tmp_path / "cache"
    before = written(tmp_path)
    with client(make_app(tree, cache, render=render)) as c:
        got = {run: c.get("/api/replay", params={"run": run}).status_code for run in bad_runs(tree)}
        # the same, percent-encoded by hand (a client that encodes the dots and slashes too)
        got_raw = c.get("/api/replay?run=%2e%2e%2felsewhere%2falgo%2fseed_0").status_code
        nul = c.get("/api/replay?run=task-v0%00").json()
        missing = c.get("/api/replay").status_code
        bad_numbers = [c.get("/api/replay", params={"run": RUN, **q}).status_code for q in
                       ({"episode": -1}, {"episode": 1000}, {"episode": "x"}, {"seconds": "nan"},
                        {"seconds": "inf"}, {"seconds": 0}, {"seconds": 301})]
    assert got == bad_runs(tree)
    assert got_raw == 404 and missing == 422 and bad_numbers == [422] * 7
    assert nul["detail"] == {"field": "run", "error": "the path has a control character (NUL, newline, ...)"}
    assert render.calls == []
    assert written(tmp_path) == before  # nothing written anywhere, the cache included


def test_replay_renders_once_into_the_cache_and_serves_it(tree, tmp_path):
    render = StandIn()
    cache = tmp_path / "cache"
    with client(make_app(tree, cache, render=render)) as c:
        first = c.get("/api/replay", params={"run": RUN, "episode": 2, "seconds": 10})
        again = c.get("/api/replay", params={"run": RUN, "episode": 2, "seconds": 10})
    assert first.status_code == again.status_code == 200
    assert first.content == again.content == GIF + b"\x02"
    assert first.headers["content-type"] == "image/gif"
    assert render.calls == [(tree / RUN, 2, 10.0)]
    assert written(cache) == [f"{RUN}/episode_2_10s.gif"]
    assert written(tree) == [f"{RUN}/config.json", f"{RUN}/curves.png"]


def test_the_temporary_cache_is_removed_at_shutdown_and_a_given_one_kept(tree, tmp_path):
    app = make_app(tree, render=StandIn())
    cache = app.state.cache
    with client(app) as c:
        assert c.get("/api/replay", params={"run": RUN}).status_code == 200
        assert written(cache) == [f"{RUN}/episode_0_30s.gif"]
    assert not cache.exists()
    given = tmp_path / "mine"
    with client(make_app(tree, given, render=StandIn())) as c:
        assert c.get("/api/replay", params={"run": RUN}).status_code == 200
    assert written(given) == [f"{RUN}/episode_0_30s.gif"]
    with pytest.raises(ValueError, match="inside the results tree"):
        make_app(tree, tree / "cache")


def test_forged_host_and_foreign_origin_are_refused(tree, tmp_path):
    with client(make_app(tree, tmp_path / "cache")) as c:
        ok = c.get("/files/" + RUN + "/curves.png")
        rebound = c.get("/api/tree", headers={"Host": "attacker.example:8766"})
        empty_host = c.get("/api/tree", headers={"Host": ""})
        ipv6 = c.get("/files/" + RUN + "/curves.png", headers={"Host": "[::1]:8766"})
        origin = c.get("/api/replay", params={"run": RUN}, headers={"Origin": "http://attacker.example"})
        own_origin = c.get("/files/" + RUN + "/curves.png", headers={"Origin": "http://localhost:8766"})
        embedded = c.get("/api/replay", params={"run": RUN},
                         headers={"Sec-Fetch-Site": "cross-site", "Sec-Fetch-Mode": "no-cors"})
        link = c.get("/", headers={"Sec-Fetch-Site": "cross-site", "Sec-Fetch-Mode": "navigate"})
    assert (ok.status_code, ipv6.status_code,
            own_origin.status_code, link.status_code) == (200, 200, 200, 200)
    assert (rebound.status_code, rebound.text) == (400, "Invalid host header")
    assert empty_host.status_code == 400
    assert origin.status_code == 403 and origin.json()["detail"]["field"] == "Origin"
    assert embedded.status_code == 403 and embedded.json()["detail"]["field"] == "Sec-Fetch-Site"


# ------------------------------------------------------------------ a real server: concurrency
@contextmanager
def served(app):
    import uvicorn

    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    end = time.monotonic() + 30
    while not server.started and thread.is_alive() and time.monotonic() < end:
        time.sleep(0.02)
    try:
        yield f"http://127.0.0.1:{sock.getsockname()[1]}"
    finally:
        server.should_exit = True
        thread.join(30)
        sock.close()


def fetch(url):
    """(status, body, Retry-After) of a GET."""
    try:
        with urllib.request.urlopen(url, timeout=60) as r:
            return r.status, r.read(), r.headers.get("Retry-After")
    except urllib.error.HTTPError as e:
        return e.code, e.read(), e.headers.get("Retry-After")


def until(predicate, what, timeout=30.0):
    end = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < end, f"gave up waiting for {what}"
        time.sleep(0.01)


def test_renders_are_bounded_and_429_beyond_with_retry_after(tree, tmp_path):
    render = StandIn(block=True)
    app = make_app(tree, tmp_path / "cache", workers=2, queue=1, render=render)
    renders = app.state.renders
    with served(app) as url:
        results = {}

        def get(key, episode):
            results[key] = fetch(f"{url}/api/replay?run={RUN}&episode={episode}")

        threads = [threading.Thread(target=get, args=(k, k)) for k in range(3)]  # 2 render, 1 waits
        for t in threads:
            t.start()
        until(lambda: renders.active == 3 and render.started.qsize() == 2, "two renders and one queued")
        refused = fetch(f"{url}/api/replay?run={RUN}&episode=2&seconds=5")  # a fourth GIF: no room
        same = threading.Thread(target=get, args=("same", 0))  # the first GIF again: joins its render
        same.start()
        until(lambda: renders.jobs and max(j.waiters for j in renders.jobs.values()) == 2, "the join")
        render.release.set()
        for t in [*threads, same]:
            t.join(60)
    assert refused[0] == 429 and refused[2] == "5" and b"3 replays are rendering or waiting" in refused[1]
    assert {k: v[:2] for k, v in results.items()} == {0: (200, GIF + b"\x00"), 1: (200, GIF + b"\x01"),
                                                      2: (200, GIF + b"\x02"), "same": (200, GIF + b"\x00")}
    assert sorted(c[1] for c in render.calls) == [0, 1, 2]  # each GIF rendered once, the refused one never
    assert renders.active == 0


def test_a_render_is_cancelled_when_its_client_leaves(tree, tmp_path):
    render = StandIn(block=True)
    app = make_app(tree, tmp_path / "cache", workers=1, queue=1, render=render)
    renders = app.state.renders
    with served(app) as url:
        host, port = url.removeprefix("http://").split(":")
        socks = []
        for episode in (0, 1):  # the first renders, the second waits in the queue
            s = socket.create_connection((host, int(port)), timeout=10)
            s.sendall(f"GET /api/replay?run={RUN}&episode={episode} HTTP/1.1\r\nHost: "
                      "127.0.0.1\r\n\r\n".encode())
            socks.append(s)
        assert render.started.get(timeout=30) == 0
        until(lambda: renders.active == 2, "one render and one queued")
        for s in socks:
            s.close()
        until(lambda: renders.active == 0, "both cancelled")
        # the pool is free again: a new request renders at once
        render.release.set()
        status, body, _ = fetch(f"{url}/api/replay?run={RUN}&episode=2")
    assert render.cancelled == [0]  # the running render stopped; the queued one never started
    assert [c[1] for c in render.calls] == [0, 2]
    assert (status, body) == (200, GIF + b"\x02")
    assert written(tmp_path / "cache") == [f"{RUN}/episode_2_30s.gif"]


# ------------------------------------------------------------------ the real renderer
@pytest.mark.skipif(not (COMMITTED / "config.json").exists(), reason="the committed results are not here")
def test_real_replay_of_a_committed_run_and_an_unfinished_one(tmp_path, monkeypatch):
    from PIL import Image

    from benchmarks import browse

    results = tmp_path / "results"
    run = results / "cat_and_mouse-v0" / "qlearning" / "seed_0"
    shutil.copytree(COMMITTED, run)
    unfinished = results / "cat_and_mouse-v0" / "qlearning" / "seed_1"
    unfinished.mkdir()
    shutil.copy(run / "config.json", unfinished / "config.json")  # no policy saved yet
    with client(make_app(results, tmp_path / "cache")) as c:
        r = c.get("/api/replay", params={"run": "cat_and_mouse-v0/qlearning/seed_0", "seconds": 2})
        bad = c.get("/api/replay", params={"run": "cat_and_mouse-v0/qlearning/seed_1", "seconds": 2})
    assert r.status_code == 200
    gif = tmp_path / "r.gif"
    gif.write_bytes(r.content)
    with Image.open(gif) as im:
        assert im.format == "GIF" and im.n_frames > 5
    assert (bad.status_code == 422 and "cannot replay "
            "cat_and_mouse-v0/qlearning/seed_1" in bad.json()["detail"]["error"])
    monkeypatch.setattr(browse, "MAX_FRAMES", 5)  # 2 s at 10 Hz: every 4th step, 6 frames at most
    with Image.open(replay_gif(run, tmp_path / "few.gif", 0, 2.0)) as im:
        assert 2 <= im.n_frames <= 6
    cancel = threading.Event()
    cancel.set()
    with pytest.raises(RenderCancelled, match="cancelled"):
        replay_gif(run, tmp_path / "never.gif", 0, 2.0, cancel=cancel)
    assert not (tmp_path / "never.gif").exists()


def test_serve_refuses_a_cache_inside_the_results_tree(tree, capsys):
    from benchmarks import report

    assert report.main(["--serve", "--results", str(tree), "--port", "0", "--cache",
                        str(tree / "replays")]) == 2
    assert f"the replay cache {tree / 'replays'} is inside the results tree {tree}" in capsys.readouterr().err
    assert not (tree / "replays").exists()


def test_a_damaged_eval_or_config_is_listed_not_a_500(tree):
    """A run whose eval.json or config.json is not JSON shows in the tree as damaged, naming the
    file; the rest of the tree is served."""
    run = tree / RUN
    (run / "eval.json").write_text('{"metrics": ')  # truncated
    other = tree / "task-v0" / "algo" / "seed_1"
    other.mkdir()
    (other / "config.json").write_bytes(b"\xff\xfe")
    with pytest.warns(UserWarning, match="cannot be read as JSON"):
        r = client(make_app(tree, tree.parent / "cache")).get("/api/tree")
    assert r.status_code == 200
    runs = {x["seed"]: x for t in r.json()["tasks"] for a in t["algos"] for x in a["runs"]}
    assert set(runs) == {0, 1}
    assert "eval.json: cannot be read as JSON" in runs[0]["damaged"]
    assert "config.json: cannot be read as JSON" in runs[1]["damaged"]
