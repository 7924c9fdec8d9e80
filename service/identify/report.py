"""What ``skylap identify`` writes: the configuration file, the summary, the plot of the fit."""

from __future__ import annotations

import dataclasses
import datetime
import math

import numpy as np

from ..config import toml_value
from .excitation import Recording
from .fit import Fitted, Identification
from .margins import Margins, Settings


def summary(ident: Identification, settings: Settings, default: Margins) -> dict:
    """The JSON summary: every fitted value with its 95 % half-width, the derived settings and the
    margins of the identified and the default settings on the identified model."""
    fitted = {f.name: {"value": getattr(ident, f.name).value, "ci95": getattr(ident, f.name).ci95}
              for f in dataclasses.fields(ident) if isinstance(getattr(ident, f.name), Fitted)}
    loop = ident.rate_loop
    return {"identified": fitted,
            "derived": {"rate_loop_time_constant_s": loop.time_constant,
                        "rate_loop_motor_tau_s": loop.motor_tau, "hover_thrust": ident.hover_thrust,
                        "wind_xy_zup_mps": list(ident.wind)},
            "residual_rms": {"rates_radps": ident.rate_residual_rms,
                             "velocity_mps": ident.velocity_residual_rms},
            "samples": ident.samples, "duration_s": ident.duration,
            "settings": settings.tables(),
            "margins": {"identified": _margins(settings.margins), "default": _margins(default)}}


def _margins(m: Margins) -> dict:
    return {"gain_db": _finite(m.gain_db), "phase_deg": _finite(m.phase_deg), "modulus": m.modulus}


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None  # JSON has no infinity


def describe(ident: Identification, settings: Settings, default_margins: Margins) -> list[str]:
    """The printed report, one line each."""
    loop = ident.rate_loop
    ms = 1000
    return [
        f"identified from {ident.duration:.0f} s of flight, {ident.samples} estimates (95 % intervals):",
        f"  loop delay          {ident.delay.value * ms:6.1f} ± {ident.delay.ci95 * ms:.1f} ms",
        f"  rate loop           wn {ident.natural_freq}, zeta {ident.damping} "
        f"(tau_r {loop.time_constant * ms:.1f} ms, motors {loop.motor_tau * ms:.1f} ms)",
        f"  motor lag (thrust)  {ident.motor_tau.value * ms:6.1f} ± {ident.motor_tau.ci95 * ms:.1f} ms",
        f"  thrust_at_full      {ident.thrust_at_full} m/s^2 (hover thrust {ident.hover_thrust:.3f})",
        f"  drag                linear {ident.rotor_drag} 1/s, quadratic {ident.body_drag} 1/m, "
        f"wind {ident.wind[0]:+.2f}, {ident.wind[1]:+.2f} m/s (z-up x, y)",
        f"  residuals           rates {ident.rate_residual_rms:.3f} rad/s RMS, "
        f"velocity {ident.velocity_residual_rms:.3f} m/s RMS",
        f"settings: latency {settings.latency * ms:.1f} ms, rate_lag {settings.rate_lag * ms:.1f} ms, "
        f"thrust_lag {settings.thrust_lag * ms:.1f} ms, horizon {settings.horizon * ms:.0f} ms, "
        f"thrust_at_full {settings.thrust_at_full:.2f}, drag {settings.rotor_drag:.3f} 1/s and "
        f"{settings.body_drag:.3f} 1/m, planned body rates up to {settings.omega_xy_max:.1f} rad/s",
        f"attitude loop on the identified model: {settings.margins} (identified settings)",
        f"                                       {default_margins} (default settings)",
    ]


def config_text(tables: dict[str, dict], ident: Identification, base: dict[str, dict]) -> str:
    """A configuration file with ``base``'s tables and ``tables`` on top of them."""
    merged = {name: dict(values) for name, values in base.items()}
    for name, values in tables.items():
        merged.setdefault(name, {}).update(values)
    lines = [f"# skylap identify, {datetime.datetime.now().isoformat(timespec='seconds')}: "
             f"{ident.duration:.0f} s of flight, {ident.samples} estimates",
             f"# loop delay {ident.delay} s, rate loop wn {ident.natural_freq} rad/s zeta {ident.damping},",
             f"# motors {ident.motor_tau} s, thrust_at_full {ident.thrust_at_full} m/s^2, "
             f"drag {ident.rotor_drag} 1/s + {ident.body_drag} 1/m"]

    def emit(prefix: str, values: dict) -> None:
        scalars = {k: v for k, v in values.items() if not isinstance(v, dict)}
        if scalars:
            lines.extend(["", f"[{prefix}]"] + [f"{k} = {toml_value(v)}" for k, v in scalars.items()])
        for k, v in values.items():
            if isinstance(v, dict):
                emit(f"{prefix}.{k}", v)

    for name, values in merged.items():
        if values:
            emit(name, values)
    return "\n".join(lines) + "\n"


def plot(rec: Recording, ident: Identification, path: str) -> None:
    """Measured against predicted: roll and pitch rates, and the velocities."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    smp = rec.samples
    t = smp[:, 0] - smp[0, 0]
    rates, vel = ident.predicted_rates, ident.predicted_velocity
    use = np.arange(len(t))[-len(vel):]
    fig, axes = plt.subplots(5, 1, figsize=(11, 12), sharex=True)
    for ax, i, name in ((axes[0], 0, "roll rate"), (axes[1], 1, "pitch rate")):
        ax.plot(t, smp[:, 10 + i], lw=0.8, label="measured")
        ax.plot(t, rates[:, i], lw=0.8, label="model")
        ax.set_ylabel(f"{name} [rad/s]")
    for ax, i, name in ((axes[2], 0, "north"), (axes[3], 1, "west"), (axes[4], 2, "up")):
        ax.plot(t, smp[:, 4 + i], lw=0.8, label="measured")
        ax.plot(t[use], vel[:, i], lw=0.8, label="model (each 0.5 s window from its fitted start)")
        ax.set_ylabel(f"v {name} [m/s]")
    for start, phase in rec.phases:
        if phase != "recover":
            for ax in axes:
                ax.axvline(start - smp[0, 0], color="0.85", lw=0.6, zorder=0)
    axes[0].legend(loc="upper right")
    axes[2].legend(loc="upper right")
    axes[-1].set_xlabel("time [s]")
    axes[0].set_title(f"skylap identify: delay {ident.delay.value * 1000:.1f} ms, "
                      f"wn {ident.natural_freq.value:.1f} rad/s, zeta {ident.damping.value:.2f}, "
                      f"motors {ident.motor_tau.value * 1000:.0f} ms, "
                      f"thrust_at_full {ident.thrust_at_full.value:.2f} m/s²")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
