"""``skylap log``: summarise or plot a flight log (:mod:`service.logtools`)."""

from __future__ import annotations

import json

from .common import CliError, output_file


def add_parser(sub) -> None:
    p = sub.add_parser("log", help="summarise or plot a flight log (.csv or .tlog)")
    actions = p.add_subparsers(dest="action", required=True)
    summary = actions.add_parser("summary", help="duration, modes over time, failsafes, loop figures")
    summary.add_argument("file", help="a skylap .csv, or any MAVLink .tlog")
    summary.add_argument("--json", action="store_true", help="print one JSON object")
    plot = actions.add_parser("plot", help="the flight: top view, altitude, speed and modes, commands")
    plot.add_argument("file", help="a skylap .csv")
    plot.add_argument("--out", type=output_file, default=None, help="PNG to write (default: FILE.png)")


def run(args) -> int:
    from service.logtools import LogError, describe, read_csv, summarise_csv, summarise_tlog

    try:
        if args.action == "summary":
            summary = summarise_tlog(args.file) if args.file.endswith(".tlog") else summarise_csv(args.file)
            print(json.dumps(summary) if args.json else "\n".join(describe(summary)))
            return 0
        from service.plots import plot_log

        out = args.out or args.file.rsplit(".", 1)[0] + ".png"
        plot_log(read_csv(args.file), out)
        print(f"wrote {out}")
        return 0
    except LogError as exc:
        raise CliError(str(exc)) from None
