"""Compiled kernels of the replanning feedback law (:mod:`service.core`): the projection over
the latency and lags, the look-ahead command and the terminal controller.

Frames are the planning frames: z-up world, FLU body, R body -> world. Each is one compiled call
per tick, so the tick has no per-step Python objects on its hot path.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..planning.plan import sample_world
from .position import heading_rate


@njit(cache=True)
def _rotation(wx: float, wy: float, wz: float, dt: float) -> np.ndarray:
    """exp(hat(w) dt): the body-frame rotation over dt at constant body rates (Rodrigues),
    written out: numba's 3x3 ``@`` goes through BLAS, whose call costs more than the product."""
    norm = math.sqrt(wx * wx + wy * wy + wz * wz)
    angle = norm * dt
    out = np.eye(3)
    if angle < 1e-12:
        return out
    kx, ky, kz = wx / norm, wy / norm, wz / norm
    s, c1 = math.sin(angle), 1 - math.cos(angle)
    out[0, 0] = 1 - c1 * (ky * ky + kz * kz)
    out[1, 1] = 1 - c1 * (kx * kx + kz * kz)
    out[2, 2] = 1 - c1 * (kx * kx + ky * ky)
    out[0, 1], out[1, 0] = -s * kz + c1 * kx * ky, s * kz + c1 * kx * ky
    out[0, 2], out[2, 0] = s * ky + c1 * kx * kz, -s * ky + c1 * kx * kz
    out[1, 2], out[2, 1] = -s * kx + c1 * ky * kz, s * kx + c1 * ky * kz
    return out


@njit(cache=True)
def _times(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A @ B for 3x3 matrices, without BLAS."""
    out = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            out[i, j] = A[i, 0] * B[0, j] + A[i, 1] * B[1, j] + A[i, 2] * B[2, j]
    return out


@njit(cache=True)
def project(pos: np.ndarray, vel: np.ndarray, R: np.ndarray, start: float, end: float,
            checkpoint: float, history: np.ndarray, rate_lag: float, thrust_lag: float,
            step: float, g: float, drag: np.ndarray):
    """The projection of :meth:`service.core.FlightCore._project`: ``history`` rows are (send
    time, wx, wy, wz, thrust), ascending; a command's rates act from its send time + ``rate_lag``
    and its thrust from its send time + ``thrust_lag``, each until the next command's do. Exact
    rotation per step, the thrust direction and the drag (:func:`_drag_into`, ``drag`` its
    rotor and body coefficients) taken at each step's midpoint. Returns the position, velocity
    and attitude at ``end``, the attitude at ``checkpoint`` (clipped into [start, end]) and the
    thrust in force at ``end`` (the earliest command's while none is yet). Until both paths have a
    command in force the vehicle is taken to be at rest."""
    n = history.shape[0]
    kr = np.searchsorted(history[:, 0], start - rate_lag, side="right") - 1  # rates in force
    kt = np.searchsorted(history[:, 0], start - thrust_lag, side="right") - 1  # thrust in force
    checkpoint = min(max(checkpoint, start), end)
    pos, vel, R = pos.copy(), vel.copy(), R.copy()
    R_checkpoint = R
    axis, acc, midpoint_vel, deceleration = np.empty(3), np.empty(3), np.empty(3), np.empty(3)
    u = start
    while u < end - 1e-12:
        piece_end = end
        if kr + 1 < n:
            piece_end = min(piece_end, history[kr + 1, 0] + rate_lag)
        if kt + 1 < n:
            piece_end = min(piece_end, history[kt + 1, 0] + thrust_lag)
        if u < checkpoint:
            piece_end = min(piece_end, checkpoint)
        if kr >= 0 and kt >= 0 and piece_end > u:
            wx, wy, wz, thrust = history[kr, 1], history[kr, 2], history[kr, 3], history[kt, 4]
            steps = max(1, int(math.ceil((piece_end - u) / step)))
            h = (piece_end - u) / steps
            half, full = _rotation(wx, wy, wz, h / 2), _rotation(wx, wy, wz, h)
            for _ in range(steps):
                for i in range(3):  # the thrust axis at the step's midpoint: (R @ half)[:, 2]
                    axis[i] = R[i, 0] * half[0, 2] + R[i, 1] * half[1, 2] + R[i, 2] * half[2, 2]
                    acc[i] = axis[i] * thrust
                acc[2] -= g
                _drag_into(vel, axis, drag, deceleration)
                for i in range(3):
                    midpoint_vel[i] = vel[i] + 0.5 * h * (acc[i] - deceleration[i])
                _drag_into(midpoint_vel, axis, drag, deceleration)
                for i in range(3):
                    a = acc[i] - deceleration[i]
                    pos[i] += vel[i] * h + 0.5 * a * h * h
                    vel[i] += a * h
                R = _times(R, full)
        u = piece_end
        if u == checkpoint:
            R_checkpoint = R
        while kr + 1 < n and history[kr + 1, 0] + rate_lag <= u + 1e-12:
            kr += 1
        while kt + 1 < n and history[kt + 1, 0] + thrust_lag <= u + 1e-12:
            kt += 1
    while kt + 1 < n and history[kt + 1, 0] + thrust_lag <= end + 1e-12:
        kt += 1
    thrust_at_end = history[max(kt, 0), 4] if n > 0 else g
    return pos, vel, R, R_checkpoint, thrust_at_end


@njit(cache=True)
def _drag_into(vel: np.ndarray, axis: np.ndarray, drag: np.ndarray, out: np.ndarray) -> None:
    """The drag's deceleration at ``vel`` (still air) with thrust axis ``axis``, into ``out``:
    rotor drag drag[0] [1/s] across the axis plus body drag drag[1] [1/m] quadratic in the
    speed, as the SITL's plant and :mod:`service.identify.fit` model it."""
    along = vel[0] * axis[0] + vel[1] * axis[1] + vel[2] * axis[2]
    body = drag[1] * math.sqrt(vel[0] * vel[0] + vel[1] * vel[1] + vel[2] * vel[2])
    for i in range(3):
        out[i] = drag[0] * (vel[i] - along * axis[i]) + body * vel[i]


@njit(cache=True)
def turn(z: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector z onto ``direction``, as a world rotation vector."""
    axis = np.array([z[1] * direction[2] - z[2] * direction[1], z[2] * direction[0] - z[0] * direction[2],
                     z[0] * direction[1] - z[1] * direction[0]])
    s, c = math.sqrt(axis @ axis), z[0] * direction[0] + z[1] * direction[1] + z[2] * direction[2]
    return np.zeros(3) if s < 1e-12 else axis / s * math.atan2(s, c)


@njit(cache=True)
def look_ahead_command(R, acc_mid, acc_end, g, horizon, heading_gain, heading):
    """The look-ahead command: the thrust at ``acc_mid`` (the plan's at the middle of the
    horizon over which the command's thrust acts), and body rates that turn the thrust axis onto
    the thrust direction at the horizon's end within the horizon (FLU, and mass-normalised
    thrust); wz holds the heading."""
    f_mid, f_end = acc_mid.copy(), acc_end.copy()
    f_mid[2] += g
    f_end[2] += g
    rates = R.T @ turn(R[:, 2], f_end / math.sqrt(f_end @ f_end)) / horizon
    rates[2] = heading_rate(heading_gain, heading, R)
    return rates, math.sqrt(f_mid @ f_mid)


@njit(cache=True)
def terminal_command(pos, vel, R, initial, durations, jerks, frame_yaw, target, duration, tau, dt,
                     integral, gains, g, horizon, thrust_at, heading_gain, heading):
    """The terminal controller: PID on the projected state around the frozen plan at ``tau``
    (rest at its end), the plan's acceleration over the horizon as feed-forward (the thrust's
    ``thrust_at`` into it), then the look-ahead command. ``integral`` is updated in place;
    ``gains`` = (natural frequency, damping, integral gain, integral limit)."""
    wn, zeta, ki, limit = gains[0], gains[1], gains[2], gains[3]
    times = np.minimum(np.maximum(np.array([tau, tau + thrust_at, tau + horizon]), 0.0), duration)
    ref = sample_world(initial, durations, jerks, frame_yaw, target, times)
    err, verr = pos - ref[0, 0], vel - ref[1, 0]
    integral[:] = np.minimum(np.maximum(integral + ki * err * dt, -limit), limit)
    feedback = -wn * wn * err - 2 * zeta * wn * verr - integral
    return look_ahead_command(R, ref[2, 1] + feedback, ref[2, 2] + feedback, g, horizon,
                              heading_gain, heading)


@njit(cache=True)
def _clip(value: float, low: float, high: float) -> float:
    """``value`` within [low, high]; nan stays nan, as np.clip."""
    return low if value < low else high if value > high else value


@njit(cache=True)
def within_limits(rates, thrust, rate_limits, thrust_limits):
    """A command's rates within +-``rate_limits`` and its thrust within ``thrust_limits`` (min, max)."""
    limited = np.empty(3)
    for i in range(3):
        limited[i] = _clip(rates[i], -rate_limits[i], rate_limits[i])
    return limited, _clip(thrust, thrust_limits[0], thrust_limits[1])


@njit(cache=True)
def plan_command(initial, durations, jerks, frame_yaw, target, thrust_at, R, g, horizon, heading_gain,
                 heading, rate_limits, thrust_limits):
    """The look-ahead command on a plan from its start (:func:`look_ahead_command`: the thrust
    at ``thrust_at``, the thrust direction at ``horizon``), within the limits (:func:`within_limits`)."""
    acc = sample_world(initial, durations, jerks, frame_yaw, target, np.array([thrust_at, horizon]))[2]
    rates, thrust = look_ahead_command(R, acc[0], acc[1], g, horizon, heading_gain, heading)
    return within_limits(rates, thrust, rate_limits, thrust_limits)


#: :func:`law_tick`'s output array: where each part of the tick lies
TICK_POS, TICK_VEL, TICK_R, TICK_R_ARRIVAL = slice(0, 3), slice(3, 6), slice(6, 15), slice(15, 24)
TICK_ACC0, TICK_RATES, TICK_THRUST = slice(24, 27), slice(27, 30), 30
TICK_SIZE = 31


@njit(cache=True)
def law_tick(pos, vel, R, start, end, checkpoint, history, rate_lag, thrust_lag, step, g, drag,
             target, capture, terminal, initial, durations, jerks, frame_yaw, plan_target, duration, tau, dt,
             integral, gains, horizon, thrust_at, heading_gain, heading, rate_limits, thrust_limits):
    """A tick of :class:`service.core.FlightCore` up to its plan, in one call: the projection
    (:func:`project`), the plan's initial acceleration (Paper II Eq. (35): the thrust in force
    less gravity and the drag; zero before the first command), the terminal controller's capture
    and release, and, when terminal, its command (:func:`terminal_command`) within the
    ``rate_limits`` and ``thrust_limits`` (min, max).

    ``capture`` = (radius, speed), or empty for no capture logic (the state only). The terminal
    controller engages within both of ``target`` and releases beyond twice either;
    ``initial, durations, jerks, frame_yaw, plan_target, duration`` are the frozen plan's, empty
    arrays when there is none (no capture then), ``tau`` the time into it. ``integral`` is zeroed at a capture and
    updated in place. Returns (terminal, the ``TICK_*`` parts in one new array): the projected
    position, velocity, attitude and arrival attitude, the plan's initial acceleration and, when
    terminal, the command's rates and thrust."""
    out = np.zeros(TICK_SIZE)
    p, v, Rp, R_arrival, thrust = project(pos, vel, R, start, end, checkpoint, history, rate_lag,
                                          thrust_lag, step, g, drag)
    out[TICK_POS], out[TICK_VEL] = p, v
    out[TICK_R], out[TICK_R_ARRIVAL] = Rp.ravel(), R_arrival.ravel()
    if history.shape[0] > 0:
        axis = Rp[:, 2].copy()
        deceleration, acc0 = np.empty(3), out[TICK_ACC0]
        _drag_into(v, axis, drag, deceleration)
        for i in range(3):
            acc0[i] = axis[i] * thrust - (g if i == 2 else 0.0) - deceleration[i]
    if capture.shape[0] == 0:
        return False, out
    distance = math.sqrt((p[0] - target[0]) ** 2 + (p[1] - target[1]) ** 2 + (p[2] - target[2]) ** 2)
    speed = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if terminal:
        terminal = distance <= 2 * capture[0] and speed <= 2 * capture[1]
    elif durations.shape[0] > 0 and distance < capture[0] and speed < capture[1]:
        terminal = True
        integral[:] = 0.0
    if terminal:
        rates, command_thrust = terminal_command(p, v, Rp, initial, durations, jerks, frame_yaw, plan_target,
                                                 duration, tau, dt, integral, gains, g, horizon, thrust_at,
                                                 heading_gain, heading)
        rates, out[TICK_THRUST] = within_limits(rates, command_thrust, rate_limits, thrust_limits)
        out[TICK_RATES] = rates
    return terminal, out
