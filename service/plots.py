"""Plots of plans (matplotlib, headless)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from protocol.frames import zup_to_ned  # noqa: E402
from service.laps import LapKind  # noqa: E402


def plot_plan(plan, path: str) -> None:
    """Position, velocity, thrust and body rates of one plan, NED."""
    from service.planning.inputs import plan_inputs

    t = np.linspace(0.0, plan.duration, 400)
    pos, vel, _, _ = plan.sample(t)
    inputs = plan_inputs(plan, t)
    fig, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    for k, name in enumerate("NED"):
        axes[0].plot(t, zup_to_ned(pos)[:, k], label=name)
        axes[1].plot(t, zup_to_ned(vel)[:, k], label=name)
    axes[0].set_ylabel("position [m]")
    axes[1].set_ylabel("velocity [m/s]")
    axes[2].plot(t, inputs.thrust)
    axes[2].axhline(plan.limits.a_max, ls="--", c="gray")
    axes[2].axhline(plan.limits.a_min, ls="--", c="gray")
    axes[2].set_ylabel("thrust [m/s^2]")
    axes[3].plot(t, np.linalg.norm(inputs.rates[:, :2], axis=1), label="|(p, q)|")
    axes[3].axhline(plan.limits.omega_xy_max, ls="--", c="gray", label="limit")
    axes[3].set_ylabel("body rate [rad/s]")
    axes[3].set_xlabel("t [s]")
    for ax in (axes[0], axes[1], axes[3]):
        ax.legend(loc="best")
    fig.suptitle(f"plan: {plan.duration:.3f} s, jerk bound {plan.jerk_bound.value}")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_plans(plans: list[tuple[str, object]], path: str) -> None:
    """Side views (north vs up) of several plans, with snapshots every 0.1 s as in Paper II Figs. 4, 6."""
    fig, ax = plt.subplots(figsize=(9, 6))
    for label, plan in plans:
        t = np.linspace(0.0, plan.duration, 300)
        pos, _, _, _ = plan.sample(t)
        ax.plot(pos[:, 0], pos[:, 2], label=f"{label}: {plan.duration:.2f} s")
        snap = np.arange(0.0, plan.duration, 0.1)
        ps, _, _, _ = plan.sample(snap)
        ax.plot(ps[:, 0], ps[:, 2], ".", ms=3, c=ax.lines[-1].get_color())
    ax.set_xlabel("north [m]")
    ax.set_ylabel("up [m]")
    ax.legend(fontsize=8)
    ax.set_title("Paper II Sec. 8.1 maneuvers")
    ax.grid(True)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_flight(track_ned: np.ndarray, plans, path: str) -> None:
    """Flown path (top view and altitude) with some of the plans made along it (Paper II Fig. 7)."""
    fig, (top, side) = plt.subplots(1, 2, figsize=(12, 5))
    for plan in plans:
        pos = zup_to_ned(plan.sample(np.linspace(0.0, plan.duration, 60))[0])
        top.plot(pos[:, 1], pos[:, 0], c="tab:orange", lw=0.8, alpha=0.7)
        side.plot(pos[:, 0], -pos[:, 2], c="tab:orange", lw=0.8, alpha=0.7)
    if len(track_ned):
        top.plot(track_ned[:, 1], track_ned[:, 0], c="tab:blue", lw=1.5, label="flown")
        side.plot(track_ned[:, 0], -track_ned[:, 2], c="tab:blue", lw=1.5)
    top.plot([], [], c="tab:orange", lw=0.8, label="planned (every 0.5 s)")
    top.set_xlabel("east [m]")
    top.set_ylabel("north [m]")
    top.set_aspect("equal")
    top.legend()
    side.set_xlabel("north [m]")
    side.set_ylabel("altitude [m]")
    fig.suptitle("skylap demo: replanning flight in the SITL")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_interception(record, path: str, title: str = "", replans_shown: int = 8) -> None:
    """One throw's interception (an :class:`service.interception.InterceptRecord`), as Paper III
    Figs. 3 and 4, side view (north vs altitude) above, top view below. Left: the candidates
    weighed when the ball was first tracked (the vehicle's start, the ball's predicted points,
    each feasible candidate's path to its point, the chosen one bold). Right: a selection of the
    interceptions replanned as the estimate converged, each tick's predicted point, the path flown
    and the ball's sightings."""
    fig, axes = plt.subplots(2, 2, figsize=(12, 9), sharex="col")

    def views(column, points_ned, *args, **kwargs):
        p = np.asarray(points_ned, dtype=float).reshape(-1, 3)
        axes[0, column].plot(p[:, 0], -p[:, 2], *args, **kwargs)
        kwargs.pop("label", None)
        axes[1, column].plot(p[:, 0], p[:, 1], *args, **kwargs)

    def path_to_meeting(interception, samples: int = 50):
        return zup_to_ned(interception.plan.sample(np.linspace(0.0, interception.t_hat, samples))[0])

    ball = np.asarray(record.ball_ned, dtype=float).reshape(-1, 3)
    for column in (0, 1):
        if len(ball):
            views(column, ball, c="0.6", lw=0.8, label="ball, sighted")
        if record.start_ned is not None:
            views(column, record.start_ned, "x", c="tab:red", ms=10, mew=2, label="vehicle at the choice")
    if record.predicted_ned:
        views(0, record.predicted_ned, ".", c="tab:blue", ms=5, label="ball, predicted (candidate times)")
    for k, candidate in enumerate(record.feasible):
        views(0, path_to_meeting(candidate), ":", c="k", lw=0.8, label="feasible candidates" if k == 0 else None)
    if record.chosen is not None:
        views(0, path_to_meeting(record.chosen), c="k", lw=2, label="chosen (t̂: the feasible times' mean)")
    replans = record.replans
    if replans:
        shown = replans[:: max(1, len(replans) // replans_shown)]
        for k, interception in enumerate(shown):
            views(1, path_to_meeting(interception), ":", c="k", lw=0.8,
                  label=f"replanned ({len(shown)} of {len(replans)})" if k == 0 else None)
        views(1, [zup_to_ned(i.q_hat) for i in replans], ".", c="tab:blue", ms=4,
              label=f"predicted point, moved {record.q_hat_shift_m * 100:.0f} cm")
    if record.flown_ned:
        views(1, record.flown_ned, c="tab:red", lw=1.5, label="flown (estimates)")
    axes[0, 0].set_title(f"Fig. 3: {record.feasible_candidates} of {record.candidates} candidate times feasible")
    axes[0, 1].set_title("Fig. 4: replanning as the estimate converges")
    for column in (0, 1):
        axes[0, column].set_ylabel("altitude [m]")
        axes[1, column].set_ylabel("east [m]")
        axes[1, column].set_xlabel("north [m]")
        for row in (0, 1):
            axes[row, column].set_aspect("equal", adjustable="datalim")
            axes[row, column].grid(True, alpha=0.3)
        axes[0, column].legend(fontsize=8, loc="best")
    fig.suptitle(title or "interception (Paper III Figs. 3 and 4)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_learning(results, mission, ilc, path: str) -> None:
    """RMS error per lap on a log scale (Paper IV Figs. 6-7) and a top view of the first and the
    last measured lap with the reference and the learnt set point (Fig. 4)."""
    learnt = [r for r in results if r.kind is LapKind.LEARNING]
    frozen = [r for r in results if r.kind is LapKind.FROZEN]
    fig, (left, right) = plt.subplots(1, 2, figsize=(13, 5))
    if learnt:
        left.semilogy([r.iteration for r in learnt], [r.rms_m for r in learnt], "o-", label="learning")
        for k, r in enumerate(learnt):
            if k == 0 or r.speed != learnt[k - 1].speed:
                left.annotate(f"λ={r.speed:.2f}", (r.iteration, r.rms_m), fontsize=8,
                              textcoords="offset points", xytext=(0, 8))
    if frozen:
        x0 = learnt[-1].iteration + 1 if learnt else 0
        left.semilogy(range(x0, x0 + len(frozen)), [r.rms_m for r in frozen], "s", c="gray",
                      label="frozen corrections")
    left.set_xlabel("iteration")
    left.set_ylabel("RMS position error [m]")
    left.grid(True, which="both", alpha=0.3)
    if learnt and any(r.thrust_saturated or r.rate_saturated for r in learnt):
        share = left.twinx()  # issue 16: how much of each lap the command spent at its limits
        share.bar([r.iteration - 0.2 for r in learnt], [100 * r.thrust_saturated for r in learnt], 0.4,
                  color="tab:orange", alpha=0.4, label="at the thrust cap")
        share.bar([r.iteration + 0.2 for r in learnt], [100 * r.rate_saturated for r in learnt], 0.4,
                  color="tab:green", alpha=0.4, label="at the rate cap")
        share.set_ylabel("share of the lap at a limit [%]")
        share.legend(loc="upper center", fontsize=8)
    left.legend()
    phase = np.linspace(0.0, mission.nominal_period, 400)
    ref = zup_to_ned(mission.sample(phase)[0])
    right.plot(ref[:, 1], ref[:, 0], "k:", label="reference")
    set_point = zup_to_ned(mission.sample(phase)[0] + ilc.correction(phase))
    right.plot(set_point[:, 1], set_point[:, 0], "--", c="tab:blue", lw=0.8, label="learnt set point")
    for r, style, label in ((learnt[0] if learnt else None, dict(c="tab:red", lw=2.0), "first lap"),
                            ((frozen or learnt)[-1] if learnt else None, dict(c="tab:blue", lw=1.0), "last lap")):
        if r is not None:
            order = np.argsort(r.phase)
            pos = zup_to_ned(r.position[order])
            right.plot(pos[:, 1], pos[:, 0], label=f"{label} (RMS {r.rms_m * 1000:.0f} mm)", **style)
    right.set_xlabel("east [m]")
    right.set_ylabel("north [m]")
    right.set_aspect("equal")
    right.legend(fontsize=8)
    last = (frozen or learnt)[-1] if learnt else None
    lap = f"; last lap {last.lap_time_s:.2f} s" if last is not None and np.isfinite(last.lap_time_s) else ""
    fig.suptitle(f"skylap: learning the {mission.name} (order {ilc.order}, {ilc.model.name}){lap}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_log(columns: dict, path: str) -> None:
    """A flight from its ``.csv`` (:func:`service.logtools.read_csv`): the top view with the
    targets, the altitude, the speed with the daemon's modes shaded, and the commands sent."""
    t = columns["t"] - columns["t"][0]
    fig, axes = plt.subplots(2, 2, figsize=(12, 8))
    top, alt, speed, cmd = axes[0, 0], axes[0, 1], axes[1, 0], axes[1, 1]
    top.plot(columns["e"], columns["n"], lw=1, label="estimate")
    top.plot(columns["target_e"], columns["target_n"], "x", ms=8, color="C3", label="targets")
    top.set_xlabel("east [m]")
    top.set_ylabel("north [m]")
    top.set_aspect("equal", adjustable="datalim")
    top.legend(loc="best")
    alt.plot(t, -columns["d"], lw=1, label="altitude")
    alt.plot(t, -columns["target_d"], "--", lw=1, color="C3", label="target")
    alt.set_ylabel("up [m]")
    alt.legend(loc="best")
    speed.plot(t, np.linalg.norm(np.column_stack([columns["vn"], columns["ve"], columns["vd"]]), axis=1), lw=1)
    speed.set_ylabel("speed [m/s]")
    colours = {"plan": "C0", "terminal": "C2", "track": "C4", "failsafe": "C3"}
    mode = columns["mode"]
    for name, colour in colours.items():
        speed.fill_between(t, 0, 1, where=mode == name, transform=speed.get_xaxis_transform(),
                           color=colour, alpha=0.12, lw=0, label=name)
    speed.legend(loc="upper right", fontsize="small")
    for key, label in (("p", "p"), ("q", "q"), ("r", "r")):
        cmd.plot(t, columns[key], lw=0.8, label=f"{label} [rad/s]")
    cmd.plot(t, 10 * columns["thrust"], lw=0.8, color="k", label="10 x thrust (normalised)")
    cmd.set_ylabel("commands sent")
    cmd.legend(loc="upper right", fontsize="small")
    for ax in (alt, speed, cmd):
        ax.set_xlabel("time [s]")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_optimal(maneuver, path: str) -> None:
    """A minimum-time maneuver as Paper I Figs. 4 and 7: states, inputs, switching functions."""
    s = maneuver.samples()
    v = maneuver.vehicle
    fig, axes = plt.subplots(4, 1, figsize=(8, 11), sharex=True)
    axes[0].plot(s["t"], s["x"], label="x [m]")
    axes[0].plot(s["t"], s["z"], label="z [m] (up)")
    axes[0].plot(s["t"], s["xd"], ls="--", label="x' [m/s]")
    axes[0].plot(s["t"], s["zd"], ls="--", label="z' [m/s]")
    axes[0].set_ylabel("position, velocity")
    axes[1].plot(s["t"], s["theta"], c="k")
    axes[1].set_ylabel("pitch theta [rad]")
    axes[2].plot(s["t"], s["rate"] / v.omega_max, label="u_R = omega / omega_max")
    axes[2].plot(s["t"], s["thrust"] / v.g, label="u_T = F / (m g)")
    axes[2].set_ylabel("inputs (non-dim.)")
    axes[3].plot(s["t"], s["phi_r"], label="Phi_R (rate, Eq. (24))")
    axes[3].plot(s["t"], s["phi_t"], label="Phi_T (thrust, Eq. (30))")
    axes[3].axhline(0.0, c="gray", lw=0.8)
    axes[3].set_ylabel("switching functions")
    axes[3].set_xlabel("t [s]")
    for arc in maneuver.arcs:
        if arc.kind in ("singular", "steady"):
            for ax in axes:
                ax.axvspan(arc.start, arc.end, color="tab:orange", alpha=0.12, lw=0)
    for ax in axes:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(loc="best", fontsize=8)
    verdict = "certified" if maneuver.certified else "NOT certified"
    fig.suptitle(f"minimum time {maneuver.duration:.4f} s ({verdict}), flips {maneuver.flips}; "
                 f"singular arcs shaded")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_optimal_sweep(maneuvers, direction: str, changes, path: str) -> None:
    """A sweep as Paper I Figs. 2 and 5: duration and switching times against distance, the
    structure changes marked, maneuvers not certified in red."""
    distance = np.array([np.hypot(m.boundary.end[0], m.boundary.end[2]) for m in maneuvers])
    fig, axes = plt.subplots(2, 1, figsize=(8, 9), sharex=True)
    ok = np.array([m.certified for m in maneuvers])
    T = np.array([m.duration for m in maneuvers])
    axes[0].plot(distance[ok], T[ok], ".", c="k", label="certified")
    if np.any(~ok):
        axes[0].plot(distance[~ok], T[~ok], "x", c="r", label="not certified")
    axes[0].set_ylabel("minimum time [s]")
    for d, m in zip(distance, maneuvers):
        edges = [a.end for a in m.arcs[:-1]]
        axes[1].plot([d] * len(edges), edges, ".", c="tab:blue", ms=3)
        axes[1].plot([d] * len(m.thrust_switches), m.thrust_switches, "+", c="tab:red", ms=4)
    axes[1].plot([], [], ".", c="tab:blue", label="rate switches / singular-arc edges")
    axes[1].plot([], [], "+", c="tab:red", label="thrust switches")
    axes[1].set_ylabel("switching times [s]")
    axes[1].set_xlabel(f"{direction} distance [m]")
    for d, _, _ in changes:
        for ax in axes:
            ax.axvline(d, c="gray", ls=":", lw=0.8)
    for ax in axes:
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(f"{direction} rest-to-rest minimum time (Paper I); dotted: structure changes")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_optimality(results: dict, path: str) -> None:
    """``skylap bench optimality``: plan and flight against the minimum time per maneuver;
    Paper I Figs. 8-10 (maximum thrust, the linear controller)."""
    panels = [k for k in ("generator", "linear", "thrust") if any(key.startswith(k) for key in results)]
    fig, axes = plt.subplots(len(panels), 1, figsize=(9, 4 * len(panels)), squeeze=False)
    for ax, panel in zip(axes[:, 0], panels):
        if panel == "generator":
            rows = results["generator"]
            names = [r["name"] for r in rows]
            y = np.arange(len(rows))
            modes = list(rows[0]["generator"])
            height = 0.8 / (len(modes) + 1)  # the modes' bars and the flight's, side by side
            for k, mode in enumerate(modes):
                ax.barh(y + height * (k - len(modes) / 2), [r["generator"][mode] / r["minimum"] for r in rows],
                        height=height, label=f"plan, {mode}")
            flights = [r["flight"] / r["minimum_planner_box"] for r in rows]
            if np.any(np.isfinite(flights)):
                ax.barh(y + height * len(modes) / 2, flights, height=height, label="flight (vs. planner-box minimum)")
            ax.axvline(1.0, c="k", lw=0.8)
            ax.set_yticks(y, names, fontsize=8)
            ax.set_xlabel("duration / minimum time")
            ax.legend(fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=4)
        elif panel == "linear":
            for direction in ("horizontal", "vertical"):
                curve = results.get(f"linear_{direction}")
                if curve:
                    d, t, m = np.array(curve).T
                    ax.semilogx(d, 100 * t / m, "o-", label=direction)
            ax.set_xlabel("distance [m]")
            ax.set_ylabel("linear controller / minimum [%]")
            ax.set_title("Paper I Figs. 9-10: the cascaded linear controller (Table 2)")
            ax.legend(fontsize=8)
        else:
            a, t, ok = np.array(results["thrust"], dtype=float).T
            ax.plot(a, t, "o-")
            ax.set_xlabel("maximum thrust [m/s^2]")
            ax.set_ylabel("minimum time, 5 m across [s]")
            ax.set_title("Paper I Fig. 8")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_spatial(result, path: str) -> None:
    """A 3-D minimum-time maneuver (the direct method's grid): position, velocity, thrust, turn rate."""
    t = result.t
    mid = 0.5 * (t[1:] + t[:-1])
    fig, axes = plt.subplots(4, 1, figsize=(8, 10), sharex=True)
    for k, name in enumerate("NED"):
        axes[0].plot(t, zup_to_ned(result.position)[:, k], label=name)
        axes[1].plot(t, zup_to_ned(result.velocity)[:, k], label=name)
    axes[0].set_ylabel("position [m]")
    axes[1].set_ylabel("velocity [m/s]")
    axes[2].step(mid, result.thrust, where="mid")
    axes[2].set_ylabel("thrust [m/s^2]")
    axes[3].step(mid, np.linalg.norm(result.turn_rate, axis=1), where="mid")
    axes[3].set_ylabel("|(p, q)| [rad/s]")
    axes[3].set_xlabel("t [s]")
    for ax in axes[:2]:
        ax.legend(loc="best", fontsize=8)
    fig.suptitle(f"3-D minimum time {result.duration:.4f} s (direct method; generator {result.generator_duration:.4f} s)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_pendulum(record, result: dict, path: str, nominal) -> None:
    """The flying inverted pendulum (a :class:`service.pendulum.PendulumRecord`), as Paper VI
    Figs. 4-6: the pendulum's and the vehicle's errors over time (measured, in the rotating
    frame C on a circle), and the path flown seen from above; with learning, Paper V Fig. 4: the
    error's coefficients per iteration."""
    a = record.arrays()
    t, phase = a["t"], a["phase"]
    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5))
    lean = a["pendulum"]
    ax = axes[0, 0]
    ax.plot(t, 100 * lean[:, 0], lw=0.8, label="p~ (radial)" if nominal.radius else "r~ (north)")
    ax.plot(t, 100 * lean[:, 1], lw=0.8, label="q~ (tangential)" if nominal.radius else "s~ (west)")
    ax.set_ylabel("pendulum from its nominal lean [cm]")
    ax = axes[1, 0]
    for k, name in enumerate(("u~", "v~", "w~") if nominal.radius else ("x~", "y~", "z~")):
        ax.plot(t, 100 * a["error"][:, k], lw=0.8, label=name)
    ax.set_ylabel("vehicle error [cm]")
    ax.set_xlabel("t [s]")
    for ax in axes[:, 0]:
        for start, name, height in ((record.engaged_at, "engaged", 1.0), (record.circling_at, "circle", 0.94)):
            if np.isfinite(start):
                ax.axvline(start, c="0.5", ls=":", lw=0.8)
                ax.annotate(f" {name}", (start, height), xycoords=("data", "axes fraction"), fontsize=8, va="top")
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    ax = axes[0, 1]
    circling = phase == "circling"
    if nominal.radius and circling.any():
        u = nominal.radius + a["error"][circling, 0]
        v = a["error"][circling, 1]
        angle = a["angle"][circling]
        ax.plot(100 * (np.cos(angle) * u - np.sin(angle) * v), 100 * (np.sin(angle) * u + np.cos(angle) * v),
                lw=0.6, label="flown (measured)")
        ring = np.linspace(0, 2 * np.pi, 200)
        ax.plot(100 * nominal.radius * np.cos(ring), 100 * nominal.radius * np.sin(ring), "k--", lw=1,
                label=f"nominal, R {nominal.radius:g} m")
        ax.set_title("Fig. 6: top view (x north, y west) [cm]")
    else:
        balancing = phase == "balancing"
        ax.plot(100 * a["error"][balancing, 0], 100 * a["error"][balancing, 1], lw=0.6, label="flown (measured)")
        ax.set_title("top view about the hold point (x north, y west) [cm]")
    ax.set_aspect("equal")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    ax = axes[1, 1]
    iterations = result.get("learning") or []
    if iterations:
        n = [i["number"] for i in iterations]
        for key, label in (("peak_error_m", "peak error"), ("mean_norm_m", "|C a0|"), ("cos_norm_m", "|C a1|"),
                           ("sin_norm_m", "|C b1|"), ("peak_height_error_m", "peak height error")):
            ax.plot(n, [100 * i[key] for i in iterations], "o-", ms=3, label=label)
        ax.set_xlabel("iteration")
        ax.set_ylabel("[cm]")
        ax.set_title("Paper V Fig. 4: learning")
        ax.legend(fontsize=8)
    else:
        ax.plot(t, a["inputs"][:, 0], lw=0.8, label="thrust a [m/s^2]")
        ax.plot(t, a["inputs"][:, 1], lw=0.8, label="mu' [rad/s]")
        ax.plot(t, a["inputs"][:, 2], lw=0.8, label="nu' [rad/s]")
        ax.set_xlabel("t [s]")
        ax.set_title("inputs sent")
        ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    state = f"fell: {result['fell_why']}" if result["fell"] else f"balanced {result['balanced_s']:.0f} s"
    fig.suptitle(f"flying inverted pendulum, L {nominal.length:g} m, "
                 + (f"circle R {nominal.radius:g} m, lap {nominal.period:.3f} s" if nominal.radius else "standstill")
                 + f": {state}")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
