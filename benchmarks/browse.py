"""The results browser: ``python -m benchmarks.report --serve [--results DIR] [--port N]``.

A local web page over a results tree (``runs/`` by default, or the committed ``results/``): every
task with the report's table (the mean over seeds ± the half-width of the 95 % interval, from
:mod:`benchmarks.report`), its comparison figure and notes; every algorithm folder with its
seeds; every run with its curves, its ``config.json`` and its ``eval.json``; and an episode replay
of any run — a GIF rendered on demand from the run's saved policy on one of its held-out
evaluation seeds (:func:`replay_gif`), cached outside the results tree (``--cache``, default a
temporary folder), so browsing never writes into ``results/``.

The server is FastAPI on uvicorn; it reads, it never changes the tree.
"""

# No `from __future__ import annotations`: FastAPI reads the handlers' annotations.
import json
import math
import tempfile
import threading
from pathlib import Path

from benchmarks.report import COLUMNS, aggregate, collect, fmt, learners_of

__all__ = ["tree", "replay_gif", "make_app", "serve"]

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
            algos.append({"name": algo, "seeds": len(g["evals"]), "cells": cells, "runs": runs})
        tasks.append({
            "name": task, "columns": [c[1] for c in COLUMNS] + [f"return {a}" for a in learners], "algos": algos,
            "figures": [_rel(results, f) for f in sorted(tdir.glob("*")) if f.suffix in FIGURES],
            "notes": (tdir / "NOTES.md").read_text() if (tdir / "NOTES.md").exists() else None,
        })
    return {"results": str(results), "tasks": tasks, "runs": sum(len(a["runs"]) for t in tasks for a in t["algos"])}


def replay_gif(run_dir: Path, out: Path, episode: int = 0, max_seconds: float = 30.0, fps: float = 10.0) -> Path:
    """Render one evaluation episode of a run's saved policy to ``out`` (a GIF): held-out env seed
    ``episode`` of the run's evaluation seeds, the first ``max_seconds`` of it, at most ``fps``
    frames per simulated second."""
    from benchmarks.registry import get_algorithm
    from benchmarks.tasks import eval_env_seeds, get_task
    from catmouse.render import save_episode

    cfg_path = Path(run_dir) / "config.json"
    if not cfg_path.exists():
        raise ValueError(f"{run_dir}: not a run folder (no config.json)")
    run = json.loads(cfg_path.read_text())["run"]
    n = run.get("eval_episodes", 30)
    if not (isinstance(episode, int) and 0 <= episode < n):
        raise ValueError(f"episode must be an integer in 0..{n - 1} (the run's held-out episodes), got {episode!r}")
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
        every = max(1, int(round(hz / fps)))
        frames, steps = [env.render()], 0
        while env.agents and steps < max_seconds * hz:
            obs, *_ = stepper.step(policy.act(obs))
            steps += 1
            if steps % every == 0:
                frames.append(env.render())
    finally:
        env.close()
    return save_episode(frames, out, fps=hz / every)


def make_app(results: Path, cache: Path):
    from fastapi import FastAPI, HTTPException, Query
    from fastapi.responses import FileResponse

    results, cache = Path(results).resolve(), Path(cache)
    app = FastAPI(title="catmouse results", docs_url=None, redoc_url=None)
    lock = threading.Lock()

    def inside(rel: str) -> Path:
        p = (results / rel).resolve()
        if not p.is_relative_to(results) or not p.is_file():
            raise HTTPException(404, {"field": "path", "error": f"{rel!r} is not a file of the results tree"})
        return p

    @app.get("/")
    def index():
        return FileResponse(STATIC / "index.html", media_type="text/html")

    cached: dict = {}

    @app.get("/api/tree")
    def get_tree(reload: bool = False):
        """The tree, read once (reading every eval.json takes seconds); ``?reload=true`` rereads it."""
        with lock:
            if reload or "tree" not in cached:
                cached["tree"] = tree(results)
            return cached["tree"]

    @app.get("/files/{rel:path}")
    def files(rel: str):
        return FileResponse(inside(rel))

    @app.get("/api/replay")
    def replay(run: str, episode: int = Query(0, ge=0, le=999), seconds: float = Query(30.0, gt=0, le=300)):
        cfg = inside(f"{run}/config.json")
        out = cache / run / f"episode_{episode}_{seconds:g}s.gif"
        with lock:  # one render at a time; a second request for the same GIF finds it made
            if not out.exists():
                try:
                    replay_gif(cfg.parent, out, episode, seconds)
                except ValueError as e:
                    raise HTTPException(422, {"field": "run", "error": str(e)}) from None
        return FileResponse(out, media_type="image/gif")

    return app


def serve(results: Path, host: str = "127.0.0.1", port: int = 8766, cache: Path | None = None) -> None:
    """Serve the browser until Ctrl-C; ``port`` 0 picks a free one (the printed URL has it)."""
    import socket

    import uvicorn

    if not any(Path(results).glob("*/*/seed_*/config.json")):
        raise ValueError(f"no runs under {results} (expected <task>/<algo>/seed_<n>/config.json)")
    sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except (OSError, OverflowError) as e:
        sock.close()
        raise ValueError(f"cannot listen on {host}:{port}: {e}") from None
    with tempfile.TemporaryDirectory(prefix="catmouse-replays-") as tmp:
        app = make_app(results, cache or Path(tmp))
        server = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False))
        print(f"results browser for {results} on http://{host}:{sock.getsockname()[1]}/ (Ctrl-C stops)", flush=True)
        try:
            server.run(sockets=[sock])
        finally:
            sock.close()
