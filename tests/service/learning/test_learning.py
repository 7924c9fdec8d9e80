"""The learning building blocks: Fourier series, closed-loop models, the update law and its
convergence (Papers IV and V), step sizes, time scaling, persistence, missions, the controller."""

import json
import math
import os

import numpy as np
import pytest
from scipy import signal

from service.control.position import TrackingGains, track
from service.learning.fourier import analyse, synthesise
from service.learning.ilc import (ClosedLoop, FourierILC, StepSize, full_model, mmse_steps,
                                  pseudo_inverse, simple_model)
from service.learning.store import CorruptStoreError, LearningStore
from service.missions.periodic import InputLimits, circle, figure_eight, sinusoid

RNG = np.random.default_rng(7)


def _random_coeffs(order, m):
    U = RNG.normal(size=(order + 1, m)) + 1j * RNG.normal(size=(order + 1, m))
    U[0] = U[0].real
    return U


# -- Fourier series -------------------------------------------------------------------------------


def test_fourier_round_trip_on_a_uniform_grid_is_exact():
    U = _random_coeffs(6, 3)
    t = np.linspace(0.0, 2.5, 200, endpoint=False)
    np.testing.assert_allclose(analyse(t, synthesise(U, t, 2.5), 2.5, 6), U, atol=1e-12)


def test_fourier_convention_matches_eqs_15_to_17():
    t = np.linspace(0.0, 2.0, 100, endpoint=False)
    w = 2 * np.pi / 2.0
    u = 0.3 + 1.5 * np.cos(2 * w * t) - 0.7 * np.sin(2 * w * t)  # r0, r2, s2
    U = analyse(t, u[:, None], 2.0, 3)[:, 0]
    np.testing.assert_allclose(U, [0.3, 0, 1.5 + 0.7j, 0], atol=1e-12)  # U_k = r_k - j s_k


def test_fourier_analysis_tolerates_irregular_sampling():
    U = _random_coeffs(4, 2)
    t = np.sort(RNG.uniform(0.0, 3.0, 400))
    assert np.abs(analyse(t, synthesise(U, t, 3.0), 3.0, 4) - U).max() < 0.05


def test_too_few_samples_for_the_order_is_an_error():
    with pytest.raises(ValueError, match="cannot resolve"):
        analyse(np.linspace(0, 1, 5), np.zeros((5, 1)), 1.0, 4)


# -- closed-loop models -----------------------------------------------------------------------------


def test_simple_model_is_the_steady_state_of_eq_11():
    """Against scipy's simulation of p'' = (p_set - p)/tau^2 - 2 zeta/tau p' driven by a sinusoid."""
    tau, zeta, w = 0.35, 0.7, 3.0
    model = simple_model(tau, zeta, 0.3, 0.8)
    t = np.linspace(0, 30, 30001)
    _, y, _ = signal.lsim(([1 / tau**2], [1, 2 * zeta / tau, 1 / tau**2]), np.cos(w * t), t)
    tail = t > 20
    G = model.response(w)[0, 0]
    np.testing.assert_allclose(y[tail], np.real(G * np.exp(1j * w * t[tail])), atol=1e-4)
    np.testing.assert_allclose(model.response(0.0), np.eye(3), atol=1e-12)


def test_full_model_lags_eq_11_by_more_than_90_degrees_at_high_harmonics():
    """Where the phase error passes 90 degrees, an update with Eq. (11)'s G+ points the wrong way."""
    simple = simple_model(0.35, 0.7, 0.3, 0.8)
    full = full_model(0.35, 0.7, 0.3, 0.8, tau_rp=0.1, tau_rate=0.02, tau_motor=0.025, latency=0.045)
    lags = [np.degrees(np.angle(simple.response(w)[0, 0] / full.response(w)[0, 0]))
            for w in (1.0, 5.0, 10.0, 20.0)]
    assert abs(lags[0]) < 5 and 0 < lags[1] < lags[2] < lags[3] and lags[2] > 90
    np.testing.assert_allclose(full.response(0.0), np.eye(3), atol=1e-12)


def _stable_system(n, m, p):
    A = RNG.normal(size=(n, n))
    A -= (np.max(np.linalg.eigvals(A).real) + 1.0) * np.eye(n)
    return A, RNG.normal(size=(n, m)), RNG.normal(size=(p, n))


def test_state_space_response_is_the_real_jacobian_of_paper_v_eq_24():
    A, B, C = _stable_system(5, 2, 3)
    model = ClosedLoop.from_state_space(A, B, C)
    w = 1.7
    n = A.shape[0]
    big = np.block([[-w * np.eye(n), -A], [-A, w * np.eye(n)]])
    J = np.block([[C, np.zeros_like(C)], [np.zeros_like(C), C]]) @ np.linalg.solve(
        big, np.block([[B, np.zeros_like(B)], [np.zeros_like(B), B]]))
    r, s = RNG.normal(size=2), RNG.normal(size=2)
    Ca_Cb = J @ np.concatenate([s, r])  # e_k = [C a_k; C b_k]
    CX = model.response(w) @ (r - 1j * s)  # C X with X = a - j b
    np.testing.assert_allclose(Ca_Cb, np.concatenate([CX.real, -CX.imag]), atol=1e-10)


def test_pseudo_inverse_of_square_wide_and_tall_models():
    for m, p in ((3, 3), (3, 2), (2, 3)):
        model = ClosedLoop.from_state_space(*_stable_system(4, m, p))
        G, Gp = model.response(2.0), pseudo_inverse(model, 2.0)
        np.testing.assert_allclose(G @ Gp @ G, G, atol=1e-10)
        if p <= m:
            np.testing.assert_allclose(G @ Gp, np.eye(p), atol=1e-10)  # a right inverse


# -- the update law and its convergence (Paper IV Eqs. (19)-(25); Paper V Sec. 3.5) ---------


def _linear_lap(ilc, model, D):
    """The exact steady-state error of a linear closed loop: Y_k = G(k W) U_k + D_k."""
    return np.array([model.response(ilc.omega(k)) @ ilc.coefficients[k] + D[k]
                     for k in range(ilc.order + 1)])


def _apply(ilc, Y, mu):
    for k in range(ilc.order + 1):
        ilc.coefficients[k] -= mu * pseudo_inverse(ilc.model, ilc.omega(k)) @ Y[k]


@pytest.mark.parametrize("gamma", [0.3, 0.6, 1.0])
def test_right_inverse_case_contracts_by_one_minus_gamma(gamma):
    model = ClosedLoop.from_state_space(*_stable_system(4, 3, 2))  # wide: G G+ = I
    ilc = FourierILC(model, 4, 2.0, n_inputs=3)
    D = _random_coeffs(4, 2)
    Y = _linear_lap(ilc, model, D)
    for _ in range(4):
        _apply(ilc, Y, gamma)
        Y_next = _linear_lap(ilc, model, D)
        np.testing.assert_allclose(Y_next, (1 - gamma) * Y, atol=1e-10)
        Y = Y_next


def test_tall_case_components_decay_or_stay():
    model = ClosedLoop.from_state_space(*_stable_system(4, 2, 3))  # 3 outputs, 2 inputs
    gamma = 0.5
    G = model.response(1.0)
    M = np.eye(3) - gamma * G @ np.linalg.pinv(G)
    eig = np.sort(np.abs(np.linalg.eigvals(M)))
    np.testing.assert_allclose(eig, [1 - gamma, 1 - gamma, 1.0], atol=1e-10)
    ilc = FourierILC(model, 2, 2.0, n_inputs=2)
    D = _random_coeffs(2, 3)
    Y = _linear_lap(ilc, model, D)
    norms = [np.linalg.norm(Y)]
    for _ in range(30):
        _apply(ilc, Y, gamma)
        Y = _linear_lap(ilc, model, D)
        norms.append(np.linalg.norm(Y))
    assert all(b <= a + 1e-12 for a, b in zip(norms, norms[1:]))  # never diverges
    residual = [D[k] - G_k @ np.linalg.pinv(G_k) @ D[k]
                for k, G_k in enumerate(model.response(ilc.omega(k)) for k in range(3))]
    np.testing.assert_allclose(Y, residual, atol=1e-6)  # what stays is what G cannot reach


def test_update_from_time_samples_removes_a_disturbance_in_one_step():
    model = simple_model(0.35, 0.7, 0.3, 0.8)
    ilc = FourierILC(model, 5, 3.0, step=StepSize("constant", 1.0), speed=0.8)
    t = np.linspace(0.0, 3.0, 300, endpoint=False)
    D = _random_coeffs(5, 3) * 0.1
    for _ in range(2):
        Y = _linear_lap(ilc, model, D)
        ilc.update(t, synthesise(Y, t, 3.0))
    assert np.abs(_linear_lap(ilc, model, D)).max() < 1e-10


# -- step sizes -------------------------------------------------------------------------------------


def test_schedule_is_eq_38():
    np.testing.assert_allclose(StepSize("schedule").sequence(6), [1, 1, 1, 0.75, 0.6, 0.5])


@pytest.mark.parametrize("text,kind", [("schedule", "schedule"), ("mmse", "mmse"), ("constant:0.6", "constant"),
                                       ("measured", "measured"), ("measured:0.05", "measured")])
def test_step_parsing(text, kind):
    assert StepSize.parse(text).kind == kind


def test_mmse_statistics_from_the_command_line():
    step = StepSize.parse("mmse:2,0.01,0.1")
    assert (step.var_d0, step.var_gamma, step.var_n) == (2.0, 0.01, 0.1)
    np.testing.assert_allclose(step.sequence(3), mmse_steps(2.0, 0.01, 0.1, 3)[0])


@pytest.mark.parametrize("text", ["constant:x", "constant:1.5", "constant:0", "fast", "mmse:1,2"])
def test_bad_steps_are_rejected(text):
    with pytest.raises(ValueError):
        StepSize.parse(text)


def test_mmse_steps_match_a_monte_carlo_of_eq_27_and_are_optimal():
    var_d0, var_g, var_n, iters, n = 1.0, 0.01, 0.05, 8, 200_000
    mu, var_y = mmse_steps(var_d0, var_g, var_n, iters)
    assert mu[0] == pytest.approx(var_d0 / (var_d0 + var_n))

    def cn(var):  # circular complex Gaussian with E|x|^2 = var
        return (RNG.normal(size=n) + 1j * RNG.normal(size=n)) * math.sqrt(var / 2)

    def simulate(steps):
        D, U, out = cn(var_d0), np.zeros(n, complex), []
        for m in steps:
            Y = D + U + cn(var_n)  # G = 1: H = U
            out.append(np.mean(np.abs(Y) ** 2))
            U, D = U - m * Y, D + cn(var_g)
        return np.array(out)

    empirical = simulate(mu)
    np.testing.assert_allclose(empirical, var_y[:iters], rtol=0.02)  # 200k samples: ~0.3 % noise
    for i in (0, 3):
        for delta in (-0.15, 0.15):
            perturbed = mu.copy()
            perturbed[i] = np.clip(mu[i] + delta, 0.0, 1.0)
            assert simulate(perturbed)[i + 1] > empirical[i + 1]


def _noisy_laps(ilc, model, D, t, noise, laps, rng):
    """``laps`` laps of a linear closed loop's error with lap-to-lap noise: every harmonic's
    coefficient gets a circular Gaussian of E|N_k|^2 = ``noise`` (per axis)."""
    Y = _linear_lap(ilc, model, D)
    phase, error, lap = [], [], []
    for i in range(laps):
        N = (rng.normal(size=Y.shape) + 1j * rng.normal(size=Y.shape)) * math.sqrt(noise / 2)
        N[0] = N[0].real
        phase.append(t)
        error.append(synthesise(Y + N, t, ilc.period))
        lap.append(np.full(len(t), i))
    return np.concatenate(phase), np.concatenate(error), np.concatenate(lap)


def test_measured_steps_find_the_noise_and_follow_eq_32_for_it():
    """Eq. (32) with Var[N] measured from the spread of 3 laps per iteration and Var[Gamma^i]
    a tenth of each update's predicted error change: the pooled estimate finds the noise; the
    steps are Eq. (32)'s for the true noise (whose optimality the Monte Carlo test above
    checks); mu stays near 1 while the corrections are large against the noise, then falls as
    the error reaches it, never above the schedule (38)."""
    model = simple_model(0.35, 0.7, 0.3, 0.8)
    t = np.linspace(0.0, 3.0, 120, endpoint=False)
    rng = np.random.default_rng(11)  # its own: under xdist the module's depends on the tests before
    D = (rng.normal(size=(5, 3)) + 1j * rng.normal(size=(5, 3))) * 0.1
    D[0] = D[0].real
    noise, fraction = 1e-4, 0.1
    ilc = FourierILC(model, 4, 3.0, step=StepSize.parse(f"measured:{fraction}"), speed=0.8)
    steps = []
    for _ in range(30):
        phase, error, lap = _noisy_laps(ilc, model, D, t, noise, 3, rng)
        ilc.measure_noise(phase, error, lap)
        steps.append(ilc.step_sizes(analyse(phase, error, 3.0, 4)))
        ilc.update(phase, error)
    steps = np.array(steps)
    np.testing.assert_allclose(ilc._noise[1:], 3 * noise, rtol=0.25)  # 3 axes, 90 lap pairs
    assert ilc._noise[0] == pytest.approx(3 * noise / 2, rel=0.25)  # Y_0 is real: half of it
    var_n = 3 * noise / 3  # one harmonic's, averaged over 3 laps
    changes = np.array(ilc._changes)
    for k in range(1, 5):
        expected = mmse_steps(np.sum(np.abs(D[k]) ** 2), fraction * changes[:, k], var_n, 30)[0]
        expected = np.minimum(expected, StepSize("schedule").sequence(30))
        np.testing.assert_allclose(steps[:, k], expected, rtol=0.1, atol=0.01)
    assert steps[0].min() > 0.95 and steps[-1].max() < 0.15


def test_measured_steps_need_two_laps_per_iteration():
    from service.laps import LapRunner, LapSettings, LearningSetup, build_learner

    mission, ilc = build_learner(LearningSetup(step="measured"), TrackingGains(), np.zeros(3))
    with pytest.raises(ValueError, match="two measured laps"):
        LapRunner(mission, ilc, LapSettings(measure_laps=1))
    with pytest.raises(ValueError, match="measure_noise"):
        ilc.update(np.linspace(0, 1, 50), np.zeros((50, 3)))
    with pytest.raises(ValueError):
        StepSize.parse("measured:-1")


# -- time scaling (Eqs. (34)-(35)) ------------------------------------------------------------------


def test_time_scaling_prediction_is_exact_for_a_disturbance_linear_in_speed():
    model = full_model(0.35, 0.7, 0.3, 0.8, 0.1, 0.02, 0.025, 0.045)
    D1, D2 = _random_coeffs(3, 3), _random_coeffs(3, 3)

    def D(lam):  # the disturbance's coefficients, affine in the speed
        return D1 + lam * D2

    ilc = FourierILC(model, 3, 3.0, speed=0.7)

    def learn_exactly():
        for k in range(4):
            ilc.coefficients[k] = -pseudo_inverse(model, ilc.omega(k)) @ D(ilc.speed)[k]

    learn_exactly()
    ilc.change_speed(0.75)  # zeroth order: keeps H, so the error is the disturbance change
    np.testing.assert_allclose(_linear_lap(ilc, model, D(0.75)), D(0.75) - D(0.7), atol=1e-10)
    assert ilc.iteration == 0
    learn_exactly()
    ilc.change_speed(0.8)  # first order from 0.7 and 0.75: exact for an affine disturbance
    np.testing.assert_allclose(_linear_lap(ilc, model, D(0.8)), 0, atol=1e-10)


# -- persistence ------------------------------------------------------------------------------------


def test_store_round_trip_keeps_other_entries(tmp_path):
    store = LearningStore(str(tmp_path / "l.json"))
    ilc = FourierILC(simple_model(0.35, 0.7, 0.3, 0.8), 3, 3.3)
    ilc.coefficients = _random_coeffs(3, 3)
    store.put("a", {"state": ilc.state()})
    store.put("b", {"x": 1})
    other = FourierILC(simple_model(0.35, 0.7, 0.3, 0.8), 3, 3.3)
    other.restore(store.get("a")["state"])
    np.testing.assert_allclose(other.coefficients, ilc.coefficients)
    assert store.get("b") == {"x": 1}
    assert [p for p in os.listdir(tmp_path) if p.endswith(".tmp")] == []


@pytest.mark.parametrize("mutate,message", [
    (lambda d: d.update(entries={"a": {"x": 2}}), "authentication"),
    (lambda d: d.update(version=1), "version"),
    (lambda d: d.update(format="other"), "not a"),
])
def test_corrupt_store_is_reported_and_left_alone(tmp_path, mutate, message):
    path = tmp_path / "l.json"
    LearningStore(str(path)).put("a", {"x": 1})
    data = json.loads(path.read_text())
    mutate(data)
    path.write_text(json.dumps(data))
    before = path.read_bytes()
    with pytest.raises(CorruptStoreError, match=message):
        LearningStore(str(path)).put("b", {"y": 1})
    assert path.read_bytes() == before


def test_truncated_store_is_reported(tmp_path):
    path = tmp_path / "l.json"
    LearningStore(str(path)).put("a", {"x": 1})
    path.write_bytes(path.read_bytes()[:20])
    with pytest.raises(CorruptStoreError, match="unreadable"):
        LearningStore(str(path)).load()


def test_a_failed_save_keeps_the_old_file(tmp_path):
    path = tmp_path / "l.json"
    store = LearningStore(str(path))
    store.put("a", {"x": 1})
    with pytest.raises(TypeError):
        store.put("b", {"bad": object()})
    assert store.load() == {"a": {"x": 1}}
    assert [p for p in os.listdir(tmp_path) if p.endswith(".tmp")] == []


def test_an_edited_store_with_a_recomputed_checksum_is_not_flown(tmp_path):
    """Issue 18: coefficients multiplied by 40 with the SHA-256 recomputed were loaded and flown."""
    import hashlib

    path = tmp_path / "l.json"
    LearningStore(str(path)).put("a", {"coefficients": [1.0, 2.0]})
    data = json.loads(path.read_text())
    data["entries"]["a"]["coefficients"] = [40.0, 80.0]
    data["hmac"] = hashlib.sha256(json.dumps(data["entries"], sort_keys=True).encode()).hexdigest()
    path.write_text(json.dumps(data))
    with pytest.raises(CorruptStoreError, match="authentication failed"):
        LearningStore(str(path)).load()
    os.unlink(tmp_path / "l.json.key")
    with pytest.raises(CorruptStoreError, match="key .* is missing"):
        LearningStore(str(path)).load()


def test_the_store_key_is_private_and_orphaned_saves_are_removed(tmp_path):
    path = tmp_path / "l.json"
    LearningStore(str(path)).put("a", {"x": 1})
    assert os.stat(tmp_path / "l.json.key").st_mode & 0o077 == 0
    (tmp_path / ".learning-abc.tmp").write_text("{")  # a save killed before its rename
    assert LearningStore(str(path)).load() == {"a": {"x": 1}}
    assert not (tmp_path / ".learning-abc.tmp").exists()
    os.chmod(tmp_path / "l.json.key", 0o644)
    with pytest.raises(CorruptStoreError, match="chmod 600"):
        LearningStore(str(path)).load()


def test_an_entry_of_the_wrong_structure_is_a_corrupt_store_not_a_crash(tmp_path):
    """Issue 18: a valid checksum over a wrong structure ended in a KeyError traceback (exit 1)."""
    from service.control.position import TrackingGains
    from service.laps import LearningSetup, build_learner, learning_key, resume

    setup = LearningSetup("circle", 0.7, 3)
    store = LearningStore(str(tmp_path / "l.json"))
    for bad in ({"speeds": {"0.7000": {"order": 3}}}, {"speeds": [1, 2]}, {"speeds": {"0.7000": 5}}):
        store.put(learning_key(setup), bad)
        _, ilc = build_learner(setup, TrackingGains(), np.zeros(3))
        with pytest.raises(CorruptStoreError, match="does not fit"):
            resume(store, setup, ilc)


def test_restore_refuses_a_mismatched_learner():
    ilc = FourierILC(simple_model(0.35, 0.7, 0.3, 0.8), 3, 3.3)
    with pytest.raises(ValueError, match="order"):
        FourierILC(simple_model(0.35, 0.7, 0.3, 0.8), 5, 3.3).restore(ilc.state())


# -- missions ---------------------------------------------------------------------------------------


def test_figure_eight_reproduces_the_thesis_timing():
    """Paper IV Sec. 4.3: 0.71 s per half-circle, 0.93 s per spline, T = 3.3 s, 6 m/s (3 %)."""
    f = figure_eight()
    durations = [d for d, _ in f.pieces]
    for d, thesis in zip(durations, (0.71, 0.93, 0.71, 0.93)):
        assert d == pytest.approx(thesis, rel=0.03)
    assert f.period == pytest.approx(3.3, rel=0.03)
    assert f.peak_speed() == pytest.approx(6.0, rel=0.03)
    thrust, rate = f.inputs(5000)
    lim = InputLimits()
    assert thrust.max() <= lim.a_max * (1 + 1e-6) and rate.max() <= lim.omega_max * (1 + 1e-6)
    assert thrust.max() > 0.99 * lim.a_max  # as fast as the limits allow: they are reached


def test_figure_eight_is_smooth_through_every_joint():
    f = figure_eight()
    for joint in np.cumsum([d for d, _ in f.pieces]):
        before, after = f.sample([joint - 1e-9]), f.sample([joint + 1e-9])
        for b, a in zip(before, after):
            np.testing.assert_allclose(b, a, atol=1e-5)


def test_speed_factor_scales_time_and_derivatives():
    f = figure_eight()
    slow = f.scaled(0.7)
    assert slow.period == pytest.approx(f.period / 0.7)
    t = 0.4
    for n, (a, b) in enumerate(zip(slow.sample([t / 0.7]), f.sample([t]))):
        np.testing.assert_allclose(a, b * 0.7**n, atol=1e-12)


def test_sinusoid_and_circle():
    s = sinusoid()  # Paper IV Sec. 4.4: average 2.1 m/s, maximum 3.1 m/s
    _, vel, _, _ = s.sample(np.linspace(0, 5, 5000, endpoint=False))
    speed = np.linalg.norm(vel, axis=1)
    assert speed.mean() == pytest.approx(2.1, abs=0.05) and speed.max() == pytest.approx(3.1, abs=0.05)
    c = circle(1.5, 3.0)
    pos, _, acc, _ = c.sample(np.linspace(0, 3, 50))
    np.testing.assert_allclose(np.linalg.norm(pos[:, :2], axis=1), 1.5)
    np.testing.assert_allclose(np.linalg.norm(acc, axis=1), 1.5 * (2 * np.pi / 3) ** 2)


# -- the tracking controller (Paper IV Eqs. (5)-(9)) -------------------------------------------------


def test_tracking_controller_at_rest_on_its_set_point_hovers():
    rates, thrust = track(TrackingGains(), np.zeros(3), np.zeros(3), np.eye(3), np.zeros(3), 0.0)
    np.testing.assert_allclose(rates, 0.0, atol=1e-12)
    assert thrust == pytest.approx(9.81)


def test_tracking_controller_rates_produce_the_wanted_thrust_axis_motion():
    """Eq. (9) inverts the kinematics: the returned rates make R13', R23' equal to Eq. (8)."""
    g = TrackingGains()
    yaw, tilt = 0.4, 0.2
    Rz = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    Rx = np.array([[1, 0, 0], [0, np.cos(tilt), -np.sin(tilt)], [0, np.sin(tilt), np.cos(tilt)]])
    R = Rz @ Rx
    set_pos = np.array([0.5, -0.3, 0.2])
    rates, thrust = track(g, np.zeros(3), np.zeros(3), R, set_pos, yaw)
    omega = np.array([[0, -rates[2], rates[1]], [rates[2], 0, -rates[0]], [-rates[1], rates[0], 0]])
    R_dot = R @ omega
    tau = np.array([g.tau_xy, g.tau_xy, g.tau_z])
    acc = set_pos / tau**2
    f = acc + [0, 0, 9.81]
    wanted = (acc[:2] / np.linalg.norm(f) - R[:2, 2]) / g.tau_rp
    np.testing.assert_allclose(R_dot[:2, 2], wanted, rtol=1e-9)
    assert thrust == pytest.approx((acc[2] + 9.81) / R[2, 2])
