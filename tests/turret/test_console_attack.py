"""A bounded attack on the real console process, on loopback (``benchmarks.turret_attack``, one
round, about 25 s): oversized bodies, 300 event-stream clients, 2,000 random requests, cross-site
simple POSTs, forged Host and Origin. Every one refused with the status it must get, every e-stop
with the token answered 200 meanwhile, no tick period of the 50 Hz loop above 25 ms (the bound
the issue names, read from the runtime's session log), and no tick with the laser on after the
e-stop latched while the attack ran."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("fastapi")

ROOT = Path(__file__).resolve().parents[2]


def _fifo_allowed() -> bool:
    """Whether this machine lets a process run under SCHED_FIFO (root or CAP_SYS_NICE), tried in a child."""
    probe = "import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(1))"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0


def test_an_attack_on_loopback_is_refused_and_never_delays_a_tick(tmp_path):
    # The loop runs under SCHED_FIFO where the machine allows it (the console's --rt-priority, as
    # docs/turret.md advises for a busy host): the 25 ms bound is the loop's, and on a machine
    # shared with other work a normal-priority loop can wake late whatever the console does.
    # It takes ~30 s on an idle 2-core machine and 130 s beside six busy processes: the timeout
    # only catches a hang.
    rt = ["--rt-priority", "20"] if _fifo_allowed() else []
    proc = subprocess.run([sys.executable, "-m", "benchmarks.turret_attack", "--rounds", "1", "--out",
                           str(tmp_path), "--name", "attack", *rt], cwd=ROOT, capture_output=True,
                          text=True, timeout=900)
    assert (tmp_path / "attack.json").exists(), proc.stdout + proc.stderr
    res = json.loads((tmp_path / "attack.json").read_text())
    ph = res["phases"]
    for name, p in ph.items():
        assert p["unexpected"] == [], (name, p["unexpected"])
    assert ph["bodies"]["by_status"] == {"401": 2, "413": 2}
    assert ph["bodies"]["max_body_bytes_sent"] < 100 << 20  # the 100 MB were never all sent: refused early
    assert ph["cross_site"]["by_status"] == {"401": 24, "403": 12}
    assert ph["forged_host"]["by_status"] == {"421": 12}
    assert ph["forged_origin"]["by_status"] == {"403": 10}
    streams = ph["streams"]
    assert streams["requests"] == 300 and streams["served"] <= 16
    assert (set(streams["by_status"]) <= {"200", "503", "429"}
            and streams["by_status"]["200"] == streams["served"])
    assert ph["random"]["requests"] == 2000
    e = res["estop_during_attack"]
    assert e["n"] > 10 and e["statuses"] == {"200": e["n"]}
    loop = res["loop"]
    assert loop["max_period_s"] <= 0.025, loop
    assert loop["laser_on_ticks_after_latch"] == 0 and loop["ticks_after_latch"] > 250
    assert res["checks"]["state_unchanged"] and res["checks"]["console_exit_0"]
    assert res["refused_as_counted_by_the_console"]["total"] >= res["requests_refused"]
    assert res["pass"] is True and proc.returncode == 0
