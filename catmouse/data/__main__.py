"""``python -m catmouse.data``: the data pipeline's commands.

``import-playmeow FILE… --out DIR`` converts PlayMeow's recordings into session logs
(:mod:`catmouse.data.playmeow`), one line per session written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from catmouse.data.playmeow import UNITS, PlayMeowImportError, import_playmeow
from catmouse.data.sessionlog import SessionLogError


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not v > 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a positive number")
    return v


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m catmouse.data", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    imp = sub.add_parser("import-playmeow", help="convert PlayMeow CSV recordings into session logs",
                         description="Convert PlayMeow's Recorder.cs CSV files into session logs (CSV + JSON "
                                     "sidecar at the physics rate). What is not given is inferred and written "
                                     "to the sidecar's 'source'.")
    imp.add_argument("files", nargs="+", type=Path, metavar="FILE", help="PlayMeow CSV files")
    imp.add_argument("--out", type=Path, required=True, help="folder for the session logs (created if missing)")
    imp.add_argument("--units", choices=("auto", *UNITS), default="auto",
                     help="length unit of the file (default: inferred from the positions' span)")
    imp.add_argument("--room", type=float, nargs=4, metavar=("MINX", "MAXX", "MINZ", "MAXZ"),
                     help="the play area in the file's units (default: from the distance_to_boundary columns)")
    imp.add_argument("--rate", type=_positive, metavar="HZ",
                     help="the file's row rate, replacing its timestamps (default: use the timestamps)")
    imp.add_argument("--physics-hz", type=_positive, default=50.0, help="rows per second written (default 50)")
    imp.add_argument("--control-hz", type=_positive, default=10.0, help="control rate in the sidecar (default 10)")
    imp.add_argument("--max-gap", type=_positive, metavar="S",
                     help="longest step between rows taken as one session (default: 5 x the median step)")
    imp.add_argument("--split-gaps", action="store_true", help="split a session at longer steps instead of failing")
    imp.add_argument("--overwrite", action="store_true", help="replace session logs that exist")
    args = parser.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    for f in args.files:
        try:
            written = import_playmeow(f, args.out, units=args.units, bounds=args.room, rate_hz=args.rate,
                                      physics_hz=args.physics_hz, control_hz=args.control_hz,
                                      max_gap=args.max_gap, split_gaps=args.split_gaps, overwrite=args.overwrite)
        except (PlayMeowImportError, SessionLogError, FileExistsError, FileNotFoundError, ValueError) as e:
            print(f"error: {e}", file=sys.stderr)
            return 2
        for p in written:
            print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
