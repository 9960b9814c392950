"""The bindings against the same references as the Rust tests."""

import pathlib

import numpy as np
import pytest

import ccmpc

REPO = pathlib.Path(__file__).resolve().parents[2]
PAPER = REPO / "scenarios" / "paper.toml"


def test_alpha_is_the_chi_squared_quantile_of_section_4_2():
    # §4.2 prints 99.607; the crate's snapshot golden/alpha_60_0999.snap pins
    # 99.607233070 (agreeing with mpmath to 1e-12 relative).
    assert ccmpc.alpha(60, 0.999) == pytest.approx(99.607233070, abs=1e-9)
    # One degree of freedom: the square of the normal quantile 1.959963984540054.
    assert ccmpc.alpha(1, 0.95) == pytest.approx(1.959963984540054**2, rel=1e-12)


def test_bad_input_raises_with_the_crate_message():
    with pytest.raises(ValueError, match=r"^P = 1.5 is outside \(0, 1\)"):
        ccmpc.alpha(60, 1.5)
    square = np.array([[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]])
    with pytest.raises(ValueError, match=r"^positions has shape \(2, 3\), expected \(k, 2\)$"):
        ccmpc.voronoi_cells(square, np.zeros((2, 3)))
    with pytest.raises(ValueError):
        ccmpc.voronoi_cells(square, np.array([[1.0, 1.0], [30.0, 0.0]]))
    with pytest.raises(ValueError, match="duration"):
        ccmpc.Scenario.from_toml("[timing]\nduration = -1.0\n")


def test_the_start_cells_of_section_4_are_the_quadrants():
    # §4: W = [-10, 10]², agents at (±1, ±1): each cell is a 10 m quadrant,
    # centre (±5, ±5), radius 5 (by hand).
    square = np.array([[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]])
    starts = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])
    cells = ccmpc.voronoi_cells(square, starts)
    assert [c["agent"] for c in cells] == [0, 1, 2, 3]
    for cell, p in zip(cells, starts):
        assert cell["H"].shape == (4, 2) and cell["H"].dtype == np.float64
        assert cell["theta"].shape == (4,) and cell["vertices"].shape == (4, 2)
        assert cell["centre"].shape == (2,)
        np.testing.assert_allclose(cell["centre"], 5.0 * np.sign(p), atol=1e-9)
        assert cell["radius"] == pytest.approx(5.0, abs=1e-9)
        # The cell is {H x <= theta}: its vertices satisfy it, with equality on two rows.
        slack = cell["theta"][None, :] - cell["vertices"] @ cell["H"].T
        assert (slack >= -1e-9).all()
        np.testing.assert_allclose(np.linalg.norm(cell["H"], axis=1), 1.0, atol=1e-12)


def test_a_short_run_has_the_documented_arrays():
    s = ccmpc.Scenario.from_toml(str(PAPER))
    assert s.name == "paper-4.4"
    d = s.to_dict()
    d["timing"]["duration"] = 1.0
    traj, summary = ccmpc.Scenario.from_dict(d).run()
    n = 4 * 5  # four agents, outer steps at 0, 0.2, ..., 0.8 s
    for key in ["t", "x", "vx", "y", "vy", "z", "x_hat", "vx_hat", "y_hat", "vy_hat",
                "cx", "cy", "radius", "solve_us"]:
        assert traj[key].shape == (n,) and traj[key].dtype == np.float64, key
    assert traj["agent"].dtype == np.int64 and list(traj["agent"][:4]) == [0, 1, 2, 3]
    assert len(traj["status"]) == n
    assert summary["outer_steps"] == 5 and summary["stopped"] is None
    with pytest.raises(ValueError):
        d["timing"]["duration"] = -1.0
        ccmpc.Scenario.from_dict(d)


def golden_table(name):
    text = (REPO / "golden" / name).read_text()
    return text.split("---\n", 2)[2].strip().splitlines()


@pytest.mark.parametrize(
    "scenario, snapshot",
    [("paper.toml", "four_uav_noisy_seed2020.snap"),
     ("paper_noise_free.toml", "four_uav_noise_free.snap")],
)
def test_the_section_4_4_run_equals_the_rust_golden_trajectories(scenario, snapshot):
    # The Rust run's snapshot (proofs_tests/experiment.rs): every 0.2 s, the
    # positions and velocities to the millimetre and each QP's status.
    traj, summary = ccmpc.Scenario.from_toml(str(REPO / "scenarios" / scenario)).run()
    rows = ["t agent x vx y vy status"] + [
        f"{t:.1f} {a + 1} {x:.3f} {vx:.3f} {y:.3f} {vy:.3f} {st}"
        for t, a, x, vx, y, vy, st in zip(traj["t"], traj["agent"], traj["x"], traj["vx"],
                                          traj["y"], traj["vy"], traj["status"])
    ]
    assert rows == golden_table(snapshot)
    assert summary["stopped"] is None and summary["outer_steps"] == 150


SQUARE = np.array([[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]])
STARTS = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])


def test_the_section_4_model_and_gain():
    # (18) at T = 0.2 s: per axis the double integrator [[1, T], [0, 1]], the
    # attitude inputs entering as B[1, 1] = g T and B[3, 0] = -g T (g = 9.81).
    m = ccmpc.Agent().model()
    T, g = 0.2, 9.81
    for axis in (0, 2):
        np.testing.assert_allclose(m["A"][axis:axis + 2, axis:axis + 2], [[1.0, T], [0.0, 1.0]],
                                   atol=1e-15)
    assert m["B"][1, 1] == pytest.approx(g * T, rel=1e-15)
    assert m["B"][3, 0] == pytest.approx(-g * T, rel=1e-15)
    np.testing.assert_array_equal(m["C"], [[1, 0, 0, 0], [0, 0, 1, 0]])
    # L against an independent computation: the Riccati difference equation
    # iterated in numpy to its fixed point, then the predictor gain
    # A P Cᵀ (C P Cᵀ + R)⁻¹ (the crate solves the DARE by doubling).
    A, C, Q, R = m["A"], m["C"], m["Q_lqe"], m["R_lqe"]
    P = Q.copy()
    for _ in range(5000):
        S = C @ P @ C.T + R
        P = A @ P @ A.T - A @ P @ C.T @ np.linalg.solve(S, C @ P @ A.T) + Q
    L = A @ P @ C.T @ np.linalg.inv(C @ P @ C.T + R)
    np.testing.assert_allclose(m["L"], L, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(m["A_L"], A - m["L"] @ C, atol=1e-15)
    assert max(abs(np.linalg.eigvals(m["A_L"]))) < 1.0


def test_an_agent_controls_from_its_start_cell():
    agent = ccmpc.Agent()
    assert agent.alpha == pytest.approx(99.607233070, abs=1e-9)
    cells = ccmpc.voronoi_cells(SQUARE, STARTS)
    # Agent 2 of §4 at (1, -1), at rest: its QP is feasible, it heads for its
    # centre (5, -5), and the input respects the bound of (10c).
    step = agent.control(np.array([1.0, 0.0, -1.0, 0.0]), cells[1])
    assert step.status == "solved" and step.applied == "optimal"
    assert step.u.shape == (2,) and step.u.dtype == np.float64
    assert step.plan.shape == (2 * 10,)
    np.testing.assert_array_equal(step.u, step.plan[:2])
    assert step.tightening.shape == (4 * 10,)
    np.testing.assert_allclose(step.centre, [5.0, -5.0], atol=1e-9)
    # The first input accelerates the agent towards its centre, +x and -y,
    # through the model's own B (not an assumed sign convention).
    m = agent.model()
    accel = m["B"] @ step.u
    assert accel[1] > 0 and accel[3] < 0
    # A cell given as its vertices gives the same step from the same state.
    again = ccmpc.Agent().control(np.array([1.0, 0.0, -1.0, 0.0]), cells[1]["vertices"])
    np.testing.assert_array_equal(again.u, step.u)
    # The agent keeps its last cell's polygon: another cell must replace it.
    other = agent.control(np.array([1.0, 0.0, -1.0, 0.0]), cells[0])
    np.testing.assert_allclose(other.centre, [5.0, 5.0], atol=1e-9)
    with pytest.raises(ValueError, match=r"^x_hat has shape \(3,\), expected \(4,\)$"):
        agent.control(np.zeros(3), cells[1])
    with pytest.raises(ValueError, match="vertices"):
        agent.control(np.zeros(4), {"H": cells[1]["H"]})


def test_the_rust_step_baseline_runs_the_same_step():
    agent = ccmpc.Agent(ccmpc.Scenario.from_toml("[controller]\nqp_backend = \"active_set\"\n"))
    cells = ccmpc.voronoi_cells(SQUARE, STARTS)
    seconds = ccmpc.rust_control_seconds(agent, np.array([1.0, 0.0, -1.0, 0.0]), cells[1], 10)
    assert 0.0 < seconds < 1.0
