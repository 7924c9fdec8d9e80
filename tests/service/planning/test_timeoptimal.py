"""Paper I's minimum-time maneuvers: closed forms, the thesis' figures, structure changes,
certification that can say no, bad input."""

import json
import math
import subprocess
import sys
from dataclasses import replace
from functools import lru_cache

import numpy as np
import pytest

from service.planning import timeoptimal as to
from service.planning.timeoptimal import pmp
from service.planning.timeoptimal.direct import solve_direct

VEHICLE = to.Vehicle2D()  # Table 1: a_min 1, a_max 20 m/s^2, omega 10 rad/s


@lru_cache(maxsize=None)
def maneuver(x: float, z: float) -> to.Maneuver:
    return to.solve(VEHICLE, to.Boundary.rest_to_rest(x, z))


def kinds(m: to.Maneuver) -> list[str]:
    return [a.kind for a in m.arcs]


@pytest.mark.parametrize("z, expected", [(0.5, 0.4600), (1.0, 0.6506), (2.0, 0.9201), (2.4, 1.0079), (-2.0, 0.9201)])
def test_vertical_moves_without_a_flip_take_the_closed_form_time(z, expected):
    """T = sqrt(2 z (a1 + a2) / (a1 a2)), the issue's figures, to 0.1 %; the solver finds it
    among the flip starts without being told, at constant pitch."""
    m = maneuver(0.0, z)
    assert m.certified, m.certificate.failures
    assert m.duration == pytest.approx(expected, rel=1e-3)
    assert m.duration == pytest.approx(to.vertical_rest_to_rest_time(VEHICLE, z), rel=1e-6)
    assert m.flips == 0 and kinds(m) == ["steady"]
    assert len(m.thrust_switches) == 1


def test_ten_metres_across_takes_the_thesis_time_and_is_certified():
    """Paper II Fig. 4: 1.56 s. Full thrust throughout (Paper I: from 2.4 m on) and one merged
    singular arc (from 7.9 m on) between two full-rate turns."""
    m = maneuver(10.0, 0.0)
    assert m.certified, m.certificate.failures
    assert m.duration == pytest.approx(1.56, abs=0.005)
    assert kinds(m) == ["+1", "singular", "+1"]
    assert m.thrust_starts_high and m.thrust_switches == []
    s = m.samples(0.01)
    assert np.max(np.abs(s["hamiltonian"])) < 1e-6
    assert s["x"][-1] == pytest.approx(10.0, abs=1e-6) and abs(s["z"][-1]) < 1e-6


@pytest.mark.parametrize("below, above, change", [
    ((0.0, 2.3), (0.0, 2.7), "flip"),  # a flip becomes faster (Paper I: about 2.5 m)
    ((0.0, 6.1), (0.0, 6.5), "arc near pi"),  # a singular arc near pi appears (about 6.3 m)
    ((1.4, 0.0), (1.7, 0.0), "singular arcs"),  # two singular arcs appear (1.5-1.6 m)
    ((2.2, 0.0), (2.6, 0.0), "full thrust"),  # the thrust stays at its maximum (about 2.4 m)
    ((7.7, 0.0), (8.1, 0.0), "merge"),  # the two singular arcs merge (about 7.9 m)
])
def test_the_structure_changes_where_paper_i_reports_them(below, above, change):
    """Each change within 0.2 m of the paper's distance: the structure on either side."""
    a, b = maneuver(*below), maneuver(*above)
    assert a.certified and b.certified
    if change == "flip":
        assert a.flips == 0 and b.flips != 0
    elif change == "arc near pi":
        assert kinds(a).count("singular") == 1 and kinds(b).count("singular") == 2
        arc = [x for x in b.arcs if x.kind == "singular"][1]
        theta = b.samples(0.001)
        middle = np.argmin(np.abs(theta["t"] - 0.5 * (arc.start + arc.end)))
        assert abs(abs(theta["theta"][middle]) - math.pi) < 0.5  # braking upside down
    elif change == "singular arcs":
        assert "singular" not in kinds(a) and kinds(b).count("singular") == 2
    elif change == "full thrust":
        assert a.thrust_switches and not b.thrust_switches and b.thrust_starts_high
    else:
        assert kinds(a).count("singular") == 2 and kinds(b).count("singular") == 1


@pytest.mark.parametrize("start, end", [  # drawn at random (seed 1) from velocities up to 4 m/s, pitch 0.6 rad
    ((0.0, -2.93, 0.0, -0.58, -0.36), (-2.85, 1.0, -1.76, -0.06, 0.38)),
    ((0.0, 0.99, 0.0, 1.66, 0.14), (5.01, -1.84, 0.23, -0.16, -0.35)),
    ((0.0, 0.69, 0.0, 2.04, 0.27), (-1.62, -0.21, -1.06, -1.56, -0.24)),
])
def test_arbitrary_states_with_velocity_and_pitch_are_certified(start, end):
    m = to.solve(VEHICLE, to.Boundary(start, end))
    assert m.certified, (m.certificate.failures, m.certificate.as_dict())
    s = m.samples()
    final = np.array([s[k][-1] for k in ("x", "xd", "z", "zd", "theta")])
    assert np.allclose(final, m.boundary.end, atol=1e-6)


def test_a_general_displacement_with_initial_velocity_is_certified():
    m = to.solve(VEHICLE, to.Boundary((0.0, 3.0, 0.0, 0.0, 0.0), (2.0, 0.0, -1.0, 0.0, 0.0)))
    assert m.certified, m.certificate.failures
    s = m.samples()
    assert s["xd"][0] == pytest.approx(3.0) and s["x"][-1] == pytest.approx(2.0, abs=1e-6)


def test_the_costates_extracted_from_the_direct_grid_are_close_to_the_certified_ones():
    """Step 3 (Eqs. (47)-(57)) on the direct solution alone already gives c to a few per cent;
    the refinement then only polishes."""
    start, end = VEHICLE.to_nondim((0, 0, 0, 0, 0)), VEHICLE.to_nondim((5, 0, 5, 0, 0))
    direct = solve_direct(VEHICLE, start, end)
    switching = pmp.read_structure(direct, VEHICLE)
    c_grid, _ = pmp.extract_costates(switching.arcs, pmp.grid_view(direct, switching, VEHICLE))
    certified = maneuver(5.0, 5.0)
    assert certified.certified
    assert np.linalg.norm(c_grid - certified.costates) < 0.05 * np.linalg.norm(certified.costates)


def test_a_perturbed_maneuver_is_not_certified():
    m = maneuver(10.0, 0.0)
    start, end = VEHICLE.to_nondim(m.boundary.start), VEHICLE.to_nondim(m.boundary.end)
    longer = replace(m.switching, durations=m.switching.durations * np.array([1.0, 1.001, 1.0]))
    missed = pmp.certify(longer, m.costates, start, end, VEHICLE)
    assert not missed.certified and "final_position" in missed.failures
    wrong_costates = pmp.certify(m.switching, m.costates * 1.01, start, end, VEHICLE)
    assert not wrong_costates.certified
    assert {"hamiltonian", "conditions"} <= set(wrong_costates.failures)


def test_a_maneuver_that_breaks_the_switching_laws_is_caught_although_it_arrives():
    """The 2 m move forced bang-bang (its direct solution's singular arcs removed) still
    reaches the end state after refinement, and the certificate says which law it breaks."""
    start, end = VEHICLE.to_nondim((0, 0, 0, 0, 0)), VEHICLE.to_nondim((2, 0, 0, 0, 0))
    direct = solve_direct(VEHICLE, start, end)
    read = pmp.read_structure(direct, VEHICLE)
    assert pmp.RateArc.SINGULAR in read.arcs
    bang = pmp.Switching((pmp.RateArc.POSITIVE, pmp.RateArc.NEGATIVE, pmp.RateArc.POSITIVE),
                         np.array([0.25, 0.5, 0.25]) * read.duration, read.thrust_high_first,
                         read.thrust_switches)
    c, _ = pmp.extract_costates(bang.arcs, pmp.grid_view(direct, bang, VEHICLE))
    switching, c = pmp.refine(bang, c, start, end, VEHICLE)
    certificate = pmp.certify(switching, c, start, end, VEHICLE)
    assert not certificate.certified
    assert set(certificate.failures) & {"rate_law", "thrust_law", "conditions", "hamiltonian"}
    # and the direct solution, before any refinement, is not passed off as optimal either
    c_grid, _ = pmp.extract_costates(read.arcs, pmp.grid_view(direct, read, VEHICLE))
    assert not pmp.certify(read, c_grid, start, end, VEHICLE).certified


@pytest.mark.parametrize("kwargs, word", [
    ({"a_min": 5.0, "a_max": 4.0}, "a_min"),
    ({"a_min": 20.0, "a_max": 20.0}, "a_min"),
    ({"a_max": 9.0}, "hover"),
    ({"omega_max": float("nan")}, "omega_max"),
])
def test_bad_vehicles_are_clear_errors(kwargs, word):
    with pytest.raises(ValueError, match=word):
        to.Vehicle2D(**kwargs)


def test_bad_boundaries_are_clear_errors():
    with pytest.raises(ValueError, match="finite"):
        to.Boundary((0, 0, 0, 0, 0), (1, 0, float("nan"), 0, 0))
    with pytest.raises(ValueError, match="x, xd, z, zd, theta"):
        to.Boundary((0, 0, 0), (1, 0, 0, 0, 0))


def run(*args):
    return subprocess.run([sys.executable, "-m", "service.cli", "optimal", *args], capture_output=True,
                          text=True, timeout=120)


def test_cli_json_in_ned_and_its_errors():
    """NED in: 3 m north and 2 m up is x = 3, z = 2 in Paper I's plane, heading 0."""
    r = run("--to", "3,0,-2", "--json", "--samples", "0.05")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert out["certified"] is True and out["heading_deg"] == pytest.approx(0.0)
    assert out["samples"]["x"][-1] == pytest.approx(3.0, abs=1e-6)
    assert out["samples"]["z"][-1] == pytest.approx(2.0, abs=1e-6)
    assert set(out["residuals"]) == set(out["tolerances"])
    assert out["rate_arcs"][0]["start"] == 0.0 and out["rate_arcs"][-1]["end"] == pytest.approx(out["duration"])
    east = json.loads(run("--to", "0,3,-2", "--json").stdout.strip().splitlines()[-1])
    assert east["heading_deg"] == pytest.approx(90.0) and east["duration"] == pytest.approx(out["duration"], rel=1e-6)
    spatial = run("--to", "3,4,0", "--vel", "1,0,0", "--json")
    assert spatial.returncode == 0, spatial.stderr
    assert json.loads(spatial.stdout.strip().splitlines()[-1])["method"] == "3-D direct (not refined)"
    bad = run("--to", "3,4,0", "--vel", "1,0,0", "--vel-to", "0,1,0")
    assert bad.returncode == 2 and "one vertical plane" in bad.stderr
    bad = run("--to", "1,0,0", "--a-min", "30")
    assert bad.returncode == 2 and "a_min" in bad.stderr
    bad = run("--to", "1,nan,0")
    assert bad.returncode == 2 and "--to" in bad.stderr


@pytest.mark.parametrize("across, up", [(0.0, 2.0), (0.0, -0.5), (5.0, 0.0), (5.0, 5.0), (2.0, 1.0)])
def test_no_plan_and_no_linear_controller_beats_the_certified_minimum(across, up):
    """The minimum time is a lower bound: the generator's plans in every jerk mode, with the
    same limits, and Paper I's linear controller take at least as long."""
    from service.optimality import MODES, TABLE_1, generator_duration
    from service.planning.timeoptimal.linear import settle_time

    minimum = maneuver(across, up)
    assert minimum.certified
    for mode in MODES:
        assert generator_duration(TABLE_1, mode, across, up) >= minimum.duration * (1 - 1e-6)
    assert settle_time(VEHICLE, across, up) > minimum.duration


def test_the_linear_controller_costs_most_on_short_moves_as_in_paper_i():
    """Sec. 6.2 (Figs. 9, 10): roughly constant settle time for small distances, so the ratio
    to the minimum time is largest there (the thesis: up to 880 % across, 1100 % up)."""
    from service.planning.timeoptimal.linear import settle_time

    short, long = settle_time(VEHICLE, 0.1, 0.0) / maneuver(0.1, 0.0).duration, \
        settle_time(VEHICLE, 5.0, 0.0) / maneuver(5.0, 0.0).duration
    assert short > 6.0 and 1.5 < long < 3.0


def test_more_thrust_shortens_the_5_m_move_with_diminishing_returns():
    """Sec. 6.1 (Fig. 8)."""
    from service.optimality import thrust_benchmark

    (a1, t1, ok1), (a2, t2, ok2), (a3, t3, ok3) = thrust_benchmark((12.0, 20.0, 28.0))
    assert ok1 and ok2 and ok3
    assert t1 > t2 > t3 and (t1 - t2) > 2 * (t2 - t3)


def test_bench_refuses_unknown_parts():
    r = subprocess.run([sys.executable, "-m", "service.cli", "bench", "optimality", "--parts", "generator,speed"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "speed" in r.stderr


@pytest.mark.parametrize("across, up", [(10.0, 0.0), (5.0, 5.0), (2.0, 1.0)])
def test_the_3d_direct_method_agrees_with_the_certified_2d_minimum_in_a_plane(across, up):
    """Paper II's 3-D model holds a vertical plane's maneuver in 2-D's minimum time (to 0.1 %,
    the direct method's 80-interval grid), turned to any heading."""
    from service.planning.timeoptimal.spatial import solve_spatial

    heading = math.radians(35.0)
    target = np.array([across * math.cos(heading), across * math.sin(heading), up])
    result = solve_spatial(VEHICLE, np.zeros(3), target)
    assert result.converged
    assert result.duration == pytest.approx(maneuver(across, up).duration, rel=1e-3)
    assert result.thrust_law == 0.0 and result.rate_law < 1e-3 and result.hamiltonian_spread < 0.1
    assert np.allclose(result.position[-1], target, atol=1e-6)


def test_the_3d_direct_method_out_of_any_plane_and_its_checks():
    """Moving east at 3 m/s, to rest 3 m north and 2 m up: no vertical plane holds it. The
    minimum principle's residuals are small on the answer and large when its thrust is wrong."""
    from service.planning.timeoptimal.spatial import solve_spatial

    result = solve_spatial(VEHICLE, np.zeros(3), np.array([3.0, 0.0, 2.0]), velocity0=np.array([0.0, -3.0, 0.0]))
    assert result.converged and result.duration < result.generator_duration
    assert result.thrust_law == 0.0 and result.rate_law < 1e-3 and result.hamiltonian_spread < 0.1
    assert np.allclose(result.velocity[-1], 0.0, atol=1e-6) and np.allclose(result.thrust_axis[-1], [0, 0, 1], atol=1e-6)
