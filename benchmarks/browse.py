"""The results browser: ``python -m benchmarks.report --serve [--results DIR] [--port N]``.

A local web page over a results tree (``runs/`` by default, or the committed ``results/``): every
task with the report's table (the mean over seeds ± the half-width of the 95 % interval, from
:mod:`benchmarks.results`), its comparison figure and notes; every algorithm folder with its
seeds; every run with its curves, its ``config.json`` and its ``eval.json``; and an episode replay
of any run — a GIF rendered on demand from the run's saved policy on one of its held-out
evaluation seeds (:func:`replay_gif`), cached outside the results tree (``--cache``, default a
temporary folder removed at exit), so browsing never writes into ``results/``.

The server is FastAPI on uvicorn; it reads, it never changes the tree. Every path a request names
resolves inside the results tree or gets 404 (a malformed one 400); one replay renders at a time and
four wait, more get 429 with ``Retry-After``, and a render nobody waits for any more is cancelled;
a ``Host`` it does not serve gets 400 and another site's ``Origin`` 403 (:func:`make_app`).
"""

# No `from __future__ import annotations`: FastAPI reads the handlers' annotations.
import json
import math
import tempfile
import threading
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

from benchmarks.results import COLUMNS, aggregate, collect, fmt, learners_of

__all__ = ["tree", "replay_gif", "RenderCancelled", "Renders", "make_app", "serve"]

STATIC = Path(__file__).with_name("browse_static")
FIGURES = (".png", ".gif", ".svg")


def _rel(results: Path, p: Path) -> str:
    return p.relative_to(results).as_posix()


def tree(results: Path) -> dict:
    """The page's view of ``results``: tasks → algorithm folders (the report's aggregated cells)
    → runs (their figures and files)."""
    results = Path(results)
    data = collect(results)
    tasks = []
    for task, groups in data.items():
        tdir = results / task
        learners = sorted({a for g in groups.values() for a in learners_of(g)})
        algos = []
        for algo, g in groups.items():
            cells = {label: fmt(aggregate(g, key), d) for key, label, d in COLUMNS} if g["evals"] else {}
            for a in learners:
                if g["evals"]:
                    cells[f"return {a}"] = fmt(aggregate(g, f"return_{a}"), 1)
            runs = []
            for seed in sorted(g["seeds"] + g["unfinished"]):
                rdir = tdir / algo / f"seed_{seed}"
                entries = sorted(rdir.iterdir())
                runs.append({
                    "id": _rel(results, rdir), "seed": seed, "finished": seed in g["seeds"],
                    "figures": [_rel(results, f) for f in entries if f.suffix in FIGURES],
                    "files": [f.name for f in entries if f.is_file()],
                })
            for seed, why in g["damaged"]:
                runs.append({"id": _rel(results, tdir / algo / f"seed_{seed}"), "seed": seed,
                             "finished": False, "damaged": why, "figures": [], "files": []})
            algos.append({"name": algo, "seeds": len(g["evals"]), "cells": cells, "runs": runs})
        tasks.append({
            "name": task, "columns": [c[1] for c in COLUMNS] + [f"return {a}" for a in learners],
            "algos": algos, "figures": [_rel(results, f) for f in sorted(tdir.glob("*"))
                                        if f.suffix in FIGURES],
            "notes": (tdir / "NOTES.md").read_text() if (tdir / "NOTES.md").exists() else None,
        })
    return {"results": str(results), "tasks": tasks,
            "runs": sum(len(a["runs"]) for t in tasks for a in t["algos"])}


class RenderCancelled(Exception):
    """A replay stopped before its end: nobody waits for it any more, or the server is stopping."""


MAX_FRAMES = 300
"""Frames of the longest replay (a 300 s replay is drawn at 1 frame a second): one render holds
them all in memory before it writes the GIF."""


def replay_gif(run_dir: Path, out: Path, episode: int = 0, max_seconds: float = 30.0, fps: float = 10.0,
               cancel: threading.Event | None = None) -> Path:
    """Render one evaluation episode of a run's saved policy to ``out`` (a GIF): held-out env seed
    ``episode`` of the run's evaluation seeds, the first ``max_seconds`` of it, at most ``fps``
    frames per simulated second and at most :data:`MAX_FRAMES` in all. Raises :class:`RenderCancelled`
    (writing nothing) once ``cancel`` is set; it is checked at every control step."""
    from benchmarks.registry import get_algorithm
    from benchmarks.tasks import eval_env_seeds, get_task
    from catmouse.render import save_episode

    cfg_path = Path(run_dir) / "config.json"
    if not cfg_path.exists():
        raise ValueError(f"{run_dir}: not a run folder (no config.json)")
    run = json.loads(cfg_path.read_text())["run"]
    n = run.get("eval_episodes", 30)
    if not (isinstance(episode, int) and 0 <= episode < n):
        raise ValueError(f"episode must be an integer in 0..{n - 1} (the run's held-out episodes), "
                         f"got {episode!r}")
    if not (0 < max_seconds <= 300 and math.isfinite(max_seconds)):
        raise ValueError(f"max_seconds must be within (0, 300], got {max_seconds!r}")
    task = get_task(run["task"]["name"])
    policy = get_algorithm(run["algo"]).load_policy(run_dir, task)
    seed = eval_env_seeds(run["seed"], n)[episode]
    env = task.make_env(render_mode="rgb_array")
    try:
        stepper = task.make_stepper(env, policy.scripted_agents())
        obs, _ = stepper.reset(seed=seed)
        policy.reset(seed)
        hz = env.config.control_hz
        # at most MAX_FRAMES frames in memory (each ~1.4 MB): a long replay is drawn at a lower rate
        every = max(1, int(round(hz / fps)), math.ceil(max_seconds * hz / MAX_FRAMES))
        frames, steps = [env.render()], 0
        while env.agents and steps < max_seconds * hz:
            if cancel is not None and cancel.is_set():
                raise RenderCancelled(f"replay of {run_dir} episode {episode} cancelled")
            obs, *_ = stepper.step(policy.act(obs))
            steps += 1
            if steps % every == 0:
                frames.append(env.render())
    finally:
        env.close()
    return save_episode(frames, out, fps=hz / every)


# --------------------------------------------------------------------------- the server
MAX_PATH = 1024
"""Characters of the longest path a request may name (``run=``, ``/files/...``)."""
LOOPBACK_HOSTS = ("localhost", "127.0.0.1", "[::1]")
RETRY_AFTER_S = 5
"""What a refused replay (HTTP 429) tells the client to wait, in seconds."""


class _Job:
    """One replay render: its future, the event that cancels it, how many requests wait for it."""

    def __init__(self):
        self.cancel = threading.Event()
        self.future: Future | None = None
        self.waiters = 0


class Renders:
    """The replay renders: at most ``workers`` at once (threads) and ``queue`` more waiting;
    :meth:`join` returns None beyond that. A GIF asked for while it renders joins that render; a
    render whose every request has left (:meth:`leave`) is cancelled; :meth:`close` cancels all.

    Args:
        render: ``render(run_dir, out, episode, seconds, cancel=event)`` writes the GIF ``out``
            (:func:`replay_gif`).
    """

    def __init__(self, render, workers: int = 1, queue: int = 4):
        self.render = render
        self.capacity = workers + queue
        self.pool = ThreadPoolExecutor(workers, thread_name_prefix="replay")
        self.lock = threading.RLock()  # a future's done-callback may run inside leave()'s cancel()
        self.jobs: dict = {}  # out path -> _Job, while a request waits for it
        self.active = 0  # renders submitted and not yet stopped, cancelled ones included
        self.closed = False

    def join(self, out: Path, run_dir: Path, episode: int, seconds: float) -> "_Job | None":
        with self.lock:
            job = self.jobs.get(out)
            if job is None:
                if self.closed or self.active >= self.capacity:
                    return None
                job = self.jobs[out] = _Job()
                self.active += 1
                job.future = self.pool.submit(self.render, run_dir, out, episode, seconds, cancel=job.cancel)
                job.future.add_done_callback(lambda _, job=job, out=out: self._done(job, out))
            job.waiters += 1
            return job

    def _done(self, job: _Job, out: Path) -> None:
        with self.lock:
            self.active -= 1
            if self.jobs.get(out) is job:
                del self.jobs[out]

    def leave(self, job: _Job, out: Path) -> None:
        """A request stops waiting for ``job``; the last one to leave an unfinished render cancels it."""
        with self.lock:
            job.waiters -= 1
            if job.waiters == 0 and not job.future.done():
                if self.jobs.get(out) is job:
                    del self.jobs[out]  # a new request for this GIF starts a new render
                job.cancel.set()
                job.future.cancel()  # one still queued never starts

    def close(self) -> None:
        with self.lock:
            self.closed = True
            for job in self.jobs.values():
                job.cancel.set()
        self.pool.shutdown(wait=True, cancel_futures=True)


def _path_in(root: Path, rel: str, field: str) -> Path:
    """``rel`` resolved inside ``root``: HTTP 400 for a malformed path (NUL or another control
    character, over :data:`MAX_PATH` characters), 404 for one that is absolute, has a ``..``
    part, or resolves (symlinks followed) outside ``root``."""
    from fastapi import HTTPException

    if len(rel) > MAX_PATH or any(ord(c) < 32 or ord(c) == 127 for c in rel):
        what = (f"over {MAX_PATH} characters" if len(rel) > MAX_PATH
                else "a control character (NUL, newline, ...)")
        raise HTTPException(400, {"field": field, "error": f"the path has {what}"})
    outside = HTTPException(404, {"field": field, "error": f"{rel!r} is not in the results tree"})
    if rel.startswith("/") or ".." in rel.split("/"):
        raise outside
    try:
        p = (root / rel).resolve()
    except (OSError, RuntimeError):  # a symlink loop, or a name the file system refuses
        raise outside from None
    if not p.is_relative_to(root):
        raise outside
    return p


def make_app(results: Path, cache: Path | None = None, hosts=LOOPBACK_HOSTS, workers: int = 1, queue: int = 4,
             render=replay_gif):
    """The browser's FastAPI app over the results tree ``results``.

    Args:
        cache: where rendered replays are kept (outside ``results``); default a temporary folder,
            removed when the app shuts down (or at exit).
        hosts: the ``Host`` names it answers (others: HTTP 400, against DNS rebinding); a request
            whose ``Origin`` is not one of them, or a subresource fetched by another site's page
            (``Sec-Fetch-Site: cross-site``), gets 403.
        workers, queue: replays rendered at once and waiting (:class:`Renders`); beyond, 429
            with ``Retry-After``. One worker: a render is mostly Python under the GIL, so a second
            thread does not render faster and doubles the memory (a 30 s replay holds ~0.4 GB of frames).
        render: the renderer (:func:`replay_gif`; tests pass a stand-in).
    """
    import asyncio
    from contextlib import asynccontextmanager
    from urllib.parse import urlsplit

    from fastapi import Depends, FastAPI, HTTPException, Query, Request
    from fastapi.responses import FileResponse, Response
    from starlette.middleware.trustedhost import TrustedHostMiddleware

    results = Path(results).resolve()
    tmp = None
    if cache is None:
        tmp = tempfile.TemporaryDirectory(prefix="catmouse-replays-")
        cache = Path(tmp.name)
    cache = Path(cache).resolve()
    if cache.is_relative_to(results):
        raise ValueError(f"the replay cache {cache} is inside the results tree {results}; browsing "
                         "never writes there")
    cache.mkdir(parents=True, exist_ok=True)
    renders = Renders(render, workers, queue)
    hosts = [h.lower() for h in hosts]

    @asynccontextmanager
    async def lifespan(app):
        try:
            yield
        finally:
            renders.close()
            if tmp is not None:
                tmp.cleanup()

    def same_origin(request: Request):
        origin = request.headers.get("origin")
        if origin is not None and ((urlsplit(origin).hostname or "").lower()
                                   not in [h.strip("[]") for h in hosts]):
            raise HTTPException(403, {"field": "Origin", "error": f"requests from {origin!r} are refused"})
        if (request.headers.get("sec-fetch-site") == "cross-site"
                and request.headers.get("sec-fetch-mode") != "navigate"):
            raise HTTPException(403, {"field": "Sec-Fetch-Site", "error": "another site's page may not "
                                      "use this server"})

    app = FastAPI(title="catmouse results", docs_url=None, redoc_url=None, openapi_url=None,
                  lifespan=lifespan, dependencies=[Depends(same_origin)])
    app.add_middleware(TrustedHostMiddleware, allowed_hosts=hosts)
    app.state.renders, app.state.cache = renders, cache
    lock = threading.Lock()
    cached: dict = {}

    @app.get("/")
    def index():
        return FileResponse(STATIC / "index.html", media_type="text/html")

    @app.get("/api/tree")
    def get_tree(reload: bool = False):
        """The tree, read once (reading every eval.json takes seconds); ``?reload=true`` rereads it."""
        with lock:
            if reload or "tree" not in cached:
                cached["tree"] = tree(results)
            return cached["tree"]

    @app.get("/files/{rel:path}")
    def files(rel: str):
        p = _path_in(results, rel, "path")
        if not p.is_file():
            raise HTTPException(404, {"field": "path", "error": f"{rel!r} is not a file of the results tree"})
        return FileResponse(p)

    @app.get("/api/replay")
    async def replay(request: Request, run: str, episode: int = Query(0, ge=0, le=999),
                     seconds: float = Query(30.0, gt=0, le=300)):
        """The GIF of a run's held-out ``episode`` (its first ``seconds``), rendered once and cached."""
        run_dir = _path_in(results, run, "run")
        if not (run_dir / "config.json").is_file():
            raise HTTPException(404, {"field": "run", "error": f"{run!r} is not a run folder of "
                                      "the results tree"})
        out = cache / run_dir.relative_to(results) / f"episode_{episode}_{seconds:g}s.gif"
        if not out.is_file():
            job = renders.join(out, run_dir, episode, seconds)
            if job is None:
                raise HTTPException(429, {"field": "run", "error": f"{renders.capacity} replays are "
                                          f"rendering or waiting; try again in {RETRY_AFTER_S} s"},
                                    headers={"Retry-After": str(RETRY_AFTER_S)})
            try:
                done = asyncio.wrap_future(job.future)
                done.add_done_callback(lambda f: f.cancelled() or f.exception())  # read, also once we left
                while not done.done():
                    if await request.is_disconnected():
                        return Response(status_code=499)  # nobody reads it; leave() cancels the render
                    await asyncio.wait([done], timeout=0.25)
            finally:
                renders.leave(job, out)
            if job.future.cancelled() or isinstance(job.future.exception(), RenderCancelled):
                raise HTTPException(503, {"field": "run", "error": "the server is stopping"})
            if (e := job.future.exception()) is not None:
                raise HTTPException(422, {"field": "run", "error": f"cannot replay {run}: {e}"})
        return FileResponse(out, media_type="image/gif")

    return app


def serve(results: Path, host: str = "127.0.0.1", port: int = 8766, cache: Path | None = None) -> None:
    """Serve the browser until Ctrl-C; ``port`` 0 picks a free one (the printed URL has it). The
    page answers ``Host`` names of loopback and ``host`` (for a wildcard address, this machine's
    names); replays are cached in ``cache``, by default a temporary folder removed at exit."""
    import socket

    import uvicorn

    if not any(Path(results).glob("*/*/seed_*/config.json")):
        raise ValueError(f"no runs under {results} (expected <task>/<algo>/seed_<n>/config.json)")
    hosts = set(LOOPBACK_HOSTS)
    if host in ("", "0.0.0.0", "::"):
        hosts |= {socket.gethostname(), socket.getfqdn()}
        try:
            hosts |= set(socket.gethostbyname_ex(socket.gethostname())[2])
        except OSError:  # a name that does not resolve: its name alone
            pass
    else:
        hosts.add(f"[{host}]" if ":" in host else host)
    app = make_app(results, cache, sorted(hosts))
    sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except (OSError, OverflowError) as e:
        sock.close()
        raise ValueError(f"cannot listen on {host}:{port}: {e}") from None
    sock.listen(2048)  # before the URL is printed: a client that reads it can connect at once
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False,
                                           timeout_graceful_shutdown=2))
    print(f"results browser for {results} on http://{host}:{sock.getsockname()[1]}/ "
          "(Ctrl-C stops)", flush=True)
    try:
        server.run(sockets=[sock])
    finally:
        sock.close()
