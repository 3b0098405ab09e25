"""``python -m catmouse.data``: the data pipeline's commands.

``import-playmeow FILE… --out DIR`` converts PlayMeow's recordings into session logs
(:mod:`catmouse.data.playmeow`), one line per session written. ``recover SESSION…`` finalises
session logs left partial (a crash, an interrupted import, a full disk) with the rows they hold
(:func:`catmouse.data.sessionlog.recover`), one line per session.

Errors are one line on stderr, ``error: <file>: <what is wrong>``, and exit status 2 (1 when a
session log could not be written, 130 when interrupted: the log being written is left partial for
``recover``).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from catmouse.data.playmeow import (CONTROL_HZ_RANGE, MAX_FIELD_CHARS, MAX_ROWS_PER_RECORDED_ROW,
                                    MAX_SESSION_ROWS, PHYSICS_HZ_RANGE, UNITS,
                                    PlayMeowImportError, import_playmeow)
from catmouse.data.sessionlog import SessionLogError, recover


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not v > 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a positive number")
    return v


def _rate(lo: float, hi: float):
    def parse(text: str) -> float:
        v = _positive(text)
        if not lo <= v <= hi:
            raise argparse.ArgumentTypeError(f"{text!r}: must be {lo:g}-{hi:g} Hz (the env's range)")
        return v
    return parse


def _error(message: str, status: int = 2) -> int:
    print(f"error: {message}", file=sys.stderr)
    return status


def _import(args) -> int:
    if args.out.exists() and not args.out.is_dir():
        return _error(f"{args.out}: --out is a file, not a folder")
    try:
        args.out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        return _error(f"{args.out}: cannot make the --out folder: {e.strerror or e}")
    for f in args.files:
        try:
            written = import_playmeow(f, args.out, units=args.units, bounds=args.room, rate_hz=args.rate,
                                      physics_hz=args.physics_hz, control_hz=args.control_hz,
                                      max_gap=args.max_gap, split_gaps=args.split_gaps,
                                      overwrite=args.overwrite)
        except (PlayMeowImportError, SessionLogError, FileExistsError, FileNotFoundError) as e:
            return _error(str(e))
        except OSError as e:  # writing the session log failed: it is left partial
            return _error(f"{e.filename}: {e.strerror}" if e.filename else f"{f}: {e}", 1)
        except KeyboardInterrupt:
            partial = sorted(str(p) for p in args.out.glob(f"{f.stem}*.csv.partial"))
            left = (f"; left partial: {', '.join(partial)} (python -m catmouse.data recover opens it)"
                    if partial else "")
            print(f"error: {f}: interrupted{left}", file=sys.stderr)
            return 130
        for p in written:
            print(p)
    return 0


def _recover(args) -> int:
    status = 0
    for s in args.sessions:
        try:
            log = recover(s)
        except (SessionLogError, OSError) as e:
            status = _error(str(e))
            continue
        torn = ", dropped a torn last row" if log.meta["recovered"]["dropped_torn_row"] else ""
        print(f"{log.path}: {log.n_rows} rows{torn}")
    return status


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m catmouse.data", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    imp = sub.add_parser(
        "import-playmeow", help="convert PlayMeow CSV recordings into session logs",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Convert PlayMeow's Recorder.cs CSV files into session logs (CSV + JSON sidecar at the\n"
                    "physics rate). What is not given is inferred and written to the sidecar's 'source'.\n\n"
                    "Limits (past them a file is refused, naming the file, before anything that "
                    f"big is made):\n  a field has at most {MAX_FIELD_CHARS:,} characters; a session (each "
                    f"part, with --split-gaps)\n  has at most {MAX_ROWS_PER_RECORDED_ROW} physics ticks per "
                    f"recorded row and {MAX_SESSION_ROWS:,} in all;\n"
                    f"  --physics-hz is {PHYSICS_HZ_RANGE[0]:g}-{PHYSICS_HZ_RANGE[1]:g} and --control-hz "
                    f"{CONTROL_HZ_RANGE[0]:g}-{CONTROL_HZ_RANGE[1]:g} (the env's ranges).\n"
                    "The file must be UTF-8 CSV with each of PlayMeow's columns once.\n\n"
                    "Interrupted, or unable to write (a full disk), the import leaves the "
                    "session log it was\nwriting partial (<name>.csv.partial); 'python -m catmouse.data "
                    "recover' opens it.")
    imp.add_argument("files", nargs="+", type=Path, metavar="FILE", help="PlayMeow CSV files")
    imp.add_argument("--out", type=Path, required=True, help="folder for the session logs "
                     "(created if missing)")
    imp.add_argument("--units", choices=("auto", *UNITS), default="auto",
                     help="length unit of the file (default: inferred from the positions' span)")
    imp.add_argument("--room", type=float, nargs=4, metavar=("MINX", "MAXX", "MINZ", "MAXZ"),
                     help="the play area in the file's units (default: from the "
                     "distance_to_boundary columns)")
    imp.add_argument("--rate", type=_positive, metavar="HZ",
                     help="the file's row rate, replacing its timestamps (default: use the timestamps)")
    imp.add_argument("--physics-hz", type=_rate(*PHYSICS_HZ_RANGE), default=50.0, metavar="HZ",
                     help=f"rows per second written, {PHYSICS_HZ_RANGE[0]:g}-{PHYSICS_HZ_RANGE[1]:g} "
                     "(default 50)")
    imp.add_argument("--control-hz", type=_rate(*CONTROL_HZ_RANGE), default=10.0, metavar="HZ",
                     help=f"control rate in the sidecar, {CONTROL_HZ_RANGE[0]:g}-{CONTROL_HZ_RANGE[1]:g} "
                     "(default 10)")
    imp.add_argument("--max-gap", type=_positive, metavar="S",
                     help="longest step between rows taken as one session (default: 5 x the median step)")
    imp.add_argument("--split-gaps", action="store_true", help="split a session at longer steps "
                     "instead of failing")
    imp.add_argument("--overwrite", action="store_true", help="replace session logs that exist")
    rec = sub.add_parser("recover", help="finalise session logs left partial, keeping the rows they hold",
                         description="Finalise session logs whose writer did not close (a crash, "
                                     "an interrupted import, a full disk): keep every whole row, drop a torn "
                                     "last one, mark the sidecar complete with what was done "
                                     "under 'recovered'.")
    rec.add_argument("sessions", nargs="+", type=Path, metavar="SESSION",
                     help="a session log: <name>, <name>.csv, <name>.csv.partial or <name>.json")
    args = parser.parse_args(argv)
    return _import(args) if args.command == "import-playmeow" else _recover(args)


if __name__ == "__main__":
    sys.exit(main())
