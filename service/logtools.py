"""``skylap log``: what a flight log says, from its files (the daemon's ``.csv`` and ``.tlog``,
or any MAVLink ``.tlog``). Pure readers; the plot is in :mod:`service.plots`."""

from __future__ import annotations

import csv
import datetime
import math
from collections import Counter

import numpy as np

from protocol.autopilots import heartbeat_mode

from .flightlog import CSV_COLUMNS


class LogError(ValueError):
    """A file that is not a skylap log (or not readable as one); the message says which."""


def read_csv(path: str) -> dict[str, np.ndarray]:
    """The columns of a skylap ``.csv`` (numbers as float arrays, empty cells nan; text as
    object arrays)."""
    try:
        with open(path, newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise LogError(f"{path}: {exc.strerror}") from None
    except (UnicodeDecodeError, csv.Error):
        raise LogError(f"{path}: not a skylap flight log (not CSV text)") from None
    if not rows or tuple(rows[0]) != CSV_COLUMNS:
        raise LogError(f"{path}: not a skylap flight log (its header is not {','.join(CSV_COLUMNS[:4])},...)")
    body = [r for r in rows[1:] if len(r) == len(CSV_COLUMNS)]
    if not body:
        raise LogError(f"{path}: no rows")
    columns = {}
    for i, name in enumerate(CSV_COLUMNS):
        values = [r[i] for r in body]
        if name in ("mode", "vehicle_mode", "failsafe"):
            columns[name] = np.array(values, dtype=object)
        else:
            columns[name] = np.array([float(v) if v else math.nan for v in values])
    return columns


def segments(times: np.ndarray, labels: np.ndarray) -> list[dict]:
    """Runs of equal ``labels``: [{"label", "start_s", "end_s"}], times relative to the first."""
    out: list[dict] = []
    t0 = times[0]
    for t, label in zip(times, labels):
        label = label or None  # an empty cell: not known yet
        if not out or out[-1]["label"] != label:
            out.append({"label": label, "start_s": float(t - t0), "end_s": float(t - t0)})
        out[-1]["end_s"] = float(t - t0)
    return out


def _iso(unix: float) -> str | None:
    if not math.isfinite(unix):
        return None
    return datetime.datetime.fromtimestamp(unix).isoformat(timespec="seconds")


def summarise_csv(path: str) -> dict:
    """Duration, wall-clock span, modes (the daemon's and the autopilot's) over time, failsafe
    episodes and reasons, loop figures while streaming, and the flight's extent."""
    c = read_csv(path)
    t = c["t"]
    streaming = c["mode"] != "idle"
    failsafe = c["mode"] == "failsafe"
    episodes = int(np.sum(failsafe[1:] & ~failsafe[:-1]) + failsafe[0])
    pos = np.column_stack([c["n"], c["e"], c["d"]])
    vel = np.column_stack([c["vn"], c["ve"], c["vd"]])
    known = np.all(np.isfinite(pos), axis=1)
    steps = np.linalg.norm(np.diff(pos[known], axis=0), axis=1)
    speed = np.linalg.norm(vel[known], axis=1)
    compute = c["compute_ms"][streaming]
    compute = compute[np.isfinite(compute)]
    ticks = t[streaming]
    gaps = np.diff(ticks) if len(ticks) > 1 else np.zeros(0)
    return {
        "file": path, "duration_s": float(t[-1] - t[0]), "rows": int(len(t)),
        "start": _iso(c["unix_time"][0]), "end": _iso(c["unix_time"][-1]),
        "modes": segments(t, c["mode"]), "vehicle_modes": segments(t, c["vehicle_mode"]),
        "failsafe": {"episodes": episodes, "seconds": float(np.sum(failsafe) * np.median(gaps)) if len(gaps) else 0.0,
                     "reasons": sorted({r for r in c["failsafe"][failsafe] if r})},
        "loop": {"ticks": int(streaming.sum()),
                 "rate_hz": float((len(ticks) - 1) / (ticks[-1] - ticks[0])) if len(ticks) > 1 else None,
                 "compute_p50_ms": float(np.median(compute)) if len(compute) else None,
                 "compute_p99_ms": float(np.percentile(compute, 99)) if len(compute) else None,
                 "max_gap_ms": float(gaps.max() * 1000) if len(gaps) else None},
        "flight": {"distance_m": float(steps.sum()), "max_speed_mps": float(speed.max()) if len(speed) else None,
                   "lowest_d_m": float(np.nanmax(c["d"])) if known.any() else None,
                   "final_ned": pos[known][-1].round(3).tolist() if known.any() else None},
    }


def summarise_tlog(path: str) -> dict:
    """Duration, message counts, and the autopilot's modes and arming over time, from any
    MAVLink telemetry log."""
    from pymavlink import mavutil

    from .link import is_autopilot_heartbeat

    try:
        reader = mavutil.mavlink_connection(path, dialect="common")
    except OSError as exc:
        raise LogError(f"{path}: {exc.strerror}") from None
    counts: Counter[str] = Counter()
    first = last = None
    modes: list[tuple[float, str]] = []
    texts: list[dict] = []
    while (msg := reader.recv_match()) is not None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            counts["BAD_DATA"] += 1
            continue
        stamp = getattr(msg, "_timestamp", None)
        first = stamp if first is None else first
        last = stamp
        counts[kind] += 1
        if kind == "HEARTBEAT" and is_autopilot_heartbeat(msg):
            armed = bool(msg.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            label = f"{heartbeat_mode(msg)}, {'armed' if armed else 'disarmed'}"
            if not modes or modes[-1][1] != label:
                modes.append((stamp, label))
        elif kind == "STATUSTEXT":
            texts.append({"t_s": stamp - first, "text": msg.text})
    if first is None:
        raise LogError(f"{path}: no MAVLink messages")
    return {"file": path, "duration_s": float(last - first), "start": _iso(first), "end": _iso(last),
            "messages": dict(counts.most_common()),
            "autopilot_modes": [{"t_s": float(t - first), "mode": label} for t, label in modes],
            "statustext": texts}


def describe(summary: dict) -> list[str]:
    """The printed summary, one line each."""
    lines = [f"{summary['file']}: {summary['duration_s']:.1f} s, {summary['start']} to {summary['end']}"]
    if "modes" in summary:
        loop, flight, fs = summary["loop"], summary["flight"], summary["failsafe"]
        lines.append("  daemon modes:   " + ", ".join(
            f"{s['label']} {s['start_s']:.1f}-{s['end_s']:.1f} s" for s in summary["modes"]))
        lines.append("  vehicle modes:  " + ", ".join(
            f"{s['label']} {s['start_s']:.1f}-{s['end_s']:.1f} s" for s in summary["vehicle_modes"]))
        lines.append(f"  failsafes:      {fs['episodes']} ({', '.join(fs['reasons']) or 'none'})")
        if loop["rate_hz"] is not None:
            lines.append(f"  loop:           {loop['ticks']} ticks at {loop['rate_hz']:.1f} Hz, compute "
                         f"p50 {loop['compute_p50_ms']:.2f} / p99 {loop['compute_p99_ms']:.2f} ms, "
                         f"longest gap {loop['max_gap_ms']:.0f} ms")
        if flight["max_speed_mps"] is not None:
            lines.append(f"  flight:         {flight['distance_m']:.1f} m flown, max speed "
                         f"{flight['max_speed_mps']:.2f} m/s, ended at {flight['final_ned']}")
    else:
        lines.append("  autopilot:      " + "; ".join(
            f"{m['t_s']:.1f} s {m['mode']}" for m in summary["autopilot_modes"]))
        lines.append("  messages:       " + ", ".join(f"{k} {v}" for k, v in list(summary["messages"].items())[:8]))
    return lines
