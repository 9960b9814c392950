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
    # The summary's claims that proofs_tests/experiment.rs asserts of the Rust
    # run, with the same thresholds, and its counts against the trajectory.
    statuses = traj["status"]
    assert summary["status_counts"] == {st: statuses.count(st) for st in set(statuses)}
    assert summary["infeasible_steps"] == statuses.count("infeasible")
    assert summary["alpha"] == pytest.approx(99.607233070, abs=1e-9)
    assert summary["inner_steps_outside_cell"] == 0
    assert summary["min_inter_agent_distance"] > 1.9
    assert summary["per_agent"][1]["first_within_0_1"] <= 3.3
    for a in summary["per_agent"]:
        assert a["gust_offset_norm"] > 0.3
        assert a["recovered_distance"] < 0.5 * a["gust_offset_norm"]
        assert sum(a["gust_offset"]) < 0.0  # against the wind (docs/errata.md#e14)
        if summary["noise_enabled"]:
            theory = summary["fast_observer_theoretical_rms_error"]
            assert a["rms_estimation_error"] == pytest.approx(theory, rel=0.05)
        else:
            assert a["max_estimation_error"] < 6e-3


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


def test_references_are_the_input_or_its_exact_tilt():
    cells = ccmpc.voronoi_cells(SQUARE, STARTS)
    x_hat = np.array([1.0, 0.0, -1.0, 0.0])
    linear = ccmpc.Agent().control(x_hat, cells[1])
    np.testing.assert_array_equal(linear.references, linear.u)
    tilt = ccmpc.Agent(ccmpc.Scenario.from_toml("[controller]\ninput_map = \"exact_tilt\"\n"))
    step = tilt.control(x_hat, cells[1])
    # theta_ref = atan(u_theta), phi_ref = atan(u_phi cos theta_ref), by hand.
    u_phi, u_theta = step.u
    theta = np.arctan(u_theta)
    np.testing.assert_allclose(step.references, [np.arctan(u_phi * np.cos(theta)), theta], rtol=1e-14)
    # The input bound is tan 30 degrees: (10c) in accelerations over g.
    assert np.max(np.abs(step.u)) <= np.tan(np.pi / 6) + 1e-12


def _section_4_continuous(g=9.81):
    # §4.1 per axis: x' = v_x, v_x' = g θ; y' = v_y, v_y' = -g φ; input (φ, θ).
    A_C = np.zeros((4, 4))
    A_C[0, 1] = A_C[2, 3] = 1.0
    B_C = np.zeros((4, 2))
    B_C[1, 1], B_C[3, 0] = g, -g
    C = np.zeros((2, 4))
    C[0, 0] = C[1, 2] = 1.0
    return A_C, B_C, C


def test_the_model_of_any_continuous_system_is_its_zero_order_hold():
    T, g = 0.2, 9.81
    A_C, B_C, C = _section_4_continuous(g)
    Q, R = ccmpc.paper_lqe_weights("prediction")
    np.testing.assert_array_equal(Q, 100.0 * np.eye(4))
    np.testing.assert_array_equal(R, np.eye(2))
    m = ccmpc.model(A_C, B_C, C, T, (1, 1), Q, R)
    # The zero-order hold of a double integrator, by hand: A = [[1, T], [0, 1]],
    # Φ = [[T, T²/2], [0, T]] per axis, B = Φ B_C.
    A = np.kron(np.eye(2), np.array([[1.0, T], [0.0, 1.0]]))
    Phi = np.kron(np.eye(2), np.array([[T, T * T / 2], [0.0, T]]))
    np.testing.assert_allclose(m["A"], A, atol=1e-14)
    np.testing.assert_allclose(m["Phi"], Phi, atol=1e-14)
    np.testing.assert_allclose(m["B"], Phi @ B_C, atol=1e-13)
    assert m["T_s"] == T and m["layout"] == (1, 1)
    # The printed model (18) is the same system: the same model and gain.
    printed = ccmpc.paper_model(T)
    np.testing.assert_allclose(printed["B"], m["B"], atol=1e-13)
    np.testing.assert_allclose(printed["L"], m["L"], rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(ccmpc.Agent().model()["L"], m["L"], rtol=1e-10, atol=1e-12)
    # P solves the filter Riccati equation (3) and L = A P Cᵀ (C P Cᵀ + R)⁻¹.
    P, A = m["P"], m["A"]
    S = C @ P @ C.T + R
    residual = A @ P @ A.T + Q - A @ P @ C.T @ np.linalg.solve(S, C @ P @ A.T) - P
    assert np.abs(residual).max() < 1e-9 * np.abs(P).max()
    np.testing.assert_allclose(m["L"], A @ P @ C.T @ np.linalg.inv(S), rtol=1e-10)
    np.testing.assert_allclose(m["A_L"], A - m["L"] @ C, atol=1e-14)
    assert m["spectral_radius"] == pytest.approx(max(abs(np.linalg.eigvals(m["A_L"]))), rel=1e-9)
    # Without weights, no observer.
    assert "L" not in ccmpc.model(A_C, B_C, C, T, (1, 1))


def test_a_single_integrator_pair_has_the_scalar_riccati_gain():
    # x' = u_x, y' = u_y, both measured: A = I, B = T I, and per axis the
    # scalar DARE P = P + q - P²/(P + r), so P = (q + sqrt(q² + 4 q r)) / 2 and
    # L = P / (P + r) (by hand).
    T, q, r = 0.5, 2.0, 3.0
    m = ccmpc.model(np.zeros((2, 2)), np.eye(2), np.eye(2), T, (0, 0), q * np.eye(2), r * np.eye(2))
    np.testing.assert_allclose(m["A"], np.eye(2), atol=1e-15)
    np.testing.assert_allclose(m["B"], T * np.eye(2), atol=1e-15)
    P = (q + np.sqrt(q * q + 4 * q * r)) / 2
    np.testing.assert_allclose(m["P"], P * np.eye(2), rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(m["L"], P / (P + r) * np.eye(2), rtol=1e-10, atol=1e-12)


def test_numbers_in_messages_read_as_a_person_writes_them():
    # Computed values as a person writes them (0.9 + 0.15 is 1.05, not
    # 1.0500000000000003), tiny ones to six digits (1.41421e-9), as in Rust.
    with pytest.raises(ValueError) as info:
        ccmpc.alpha(60, 0.9 + (0.1 + 0.05))
    assert str(info.value) == (
        "P = 1.05 is outside (0, 1): the chance level must be a probability strictly "
        "between 0 and 1"
    )
    A_C, B_C, C = _section_4_continuous()
    for T, shown in [(-(0.1 + 0.05), "-0.15"), (-(2**0.5) * 1e-9, "-1.41421e-9")]:
        with pytest.raises(ValueError) as info:
            ccmpc.model(A_C, B_C, C, T, (1, 1))
        assert str(info.value) == (
            f"sampling period T_s = {shown} is invalid, expected a finite T_s > 0"
        )
    square = np.array([[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]])
    with pytest.raises(ValueError) as info:
        ccmpc.voronoi_cells(square, np.array([[1.0, 1.0], [10.0 + (0.1 + 0.05), 0.0]]))
    assert str(info.value) == (
        "agent 1 at (10.15, 0) lies outside the region W: it violates a facet by 0.15 "
        "(tolerance 2.82843e-8)"
    )


def test_a_model_the_crate_refuses_raises_with_its_message():
    A_C, B_C, C = _section_4_continuous()
    with pytest.raises(ValueError, match=r"^\(A_C, B_C\) is not controllable: .* rank 2, expected n = 4"):
        ccmpc.model(A_C, B_C[:, :1], C, 0.2, (1, 1))
    with pytest.raises(ValueError, match=r"sampling period T_s = -0.2 is invalid"):
        ccmpc.model(A_C, B_C, C, -0.2, (1, 1))
    with pytest.raises(ValueError, match="layout"):
        ccmpc.model(A_C, B_C, C, 0.2, (2, 1))
    with pytest.raises(ValueError, match=r"^Q and R: give both"):
        ccmpc.model(A_C, B_C, C, 0.2, (1, 1), Q=np.eye(4))
    with pytest.raises(ValueError, match=r"expected \"prediction\" or \"fast\""):
        ccmpc.paper_lqe_weights("slow")


def test_scenario_fields_are_edited_by_their_path():
    s = ccmpc.Scenario.from_toml(str(PAPER))
    assert s["timing.duration"] == 30.0
    assert s["agents.1.position"] == [1.0, -1.0]
    s["timing.duration"] = 0.4
    s["controller.qp_backend"] = "active_set"
    assert s["timing.duration"] == 0.4
    traj, summary = s.run()
    assert sorted(set(traj["t"].tolist())) == pytest.approx([0.0, 0.2])
    # A refused value leaves the scenario as it was.
    with pytest.raises(ValueError, match="duration"):
        s["timing.duration"] = -1.0
    assert s["timing.duration"] == 0.4
    with pytest.raises(KeyError, match=r"no field 'duraton' in 'timing' \(its fields: .*duration"):
        s["timing.duraton"] = 1.0
    with pytest.raises(KeyError, match=r"'7' is not an index of 'agents' \(a list of 4\)"):
        s["agents.7.position"]
    # The text of a scenario file reads back as the same scenario.
    assert ccmpc.Scenario.from_toml(s.to_toml()).to_dict() == s.to_dict()


def test_an_offset_free_agent_estimates_the_gust_as_a_state():
    # Extension beyond the paper (docs/offset_free.md): the estimate is
    # [x, v_x, y, v_y, d_x, d_y] and the controller is built on that plant.
    s = ccmpc.Scenario.from_toml(str(PAPER))
    s["controller.disturbance"] = "estimated"
    agent = ccmpc.Agent(s)
    m = agent.model()
    assert m["A"].shape == (6, 6) and m["L"].shape == (6, 2) and "Q_lqe" not in m
    cells = ccmpc.voronoi_cells(SQUARE, STARTS)
    step = agent.control(np.array([1.0, 0.0, -1.0, 0.0, 0.0, 0.0]), cells[1])
    assert step.status == "solved" and step.u.shape == (2,)
    accel = m["B"] @ step.u
    assert accel[1] > 0 and accel[3] < 0
    with pytest.raises(ValueError, match=r"^x_hat has shape \(4,\), expected \(6,\)$"):
        agent.control(np.zeros(4), cells[1])


def test_the_recursive_safeguard_is_one_switch_of_the_scenario():
    # Extension beyond the paper (docs/safety.md): twelve agents in the
    # paper's square with the Bonferroni split fall back without the
    # safeguard and never with it, and no true position leaves its cell.
    s = ccmpc.Scenario.from_toml(str(REPO / "scenarios" / "square12.toml"))
    s["controller.tightening"] = "bonferroni"
    s["timing.duration"] = 6.0
    _, plain = s.run()
    s["controller.safeguard"] = "recursive"
    assert s["controller.safeguard"] == "recursive"
    traj, guarded = s.run()
    assert plain["infeasible_steps"] > 0
    assert guarded["infeasible_steps"] == 0
    assert set(traj["status"]) <= {"solved", "relaxed"}
    assert guarded["inner_steps_outside_cell"] == 0
    # One agent alone: its cell is its fixed region, the step says its case.
    s2 = ccmpc.Scenario.from_toml(str(PAPER))
    s2["controller.safeguard"] = "recursive"
    agent = ccmpc.Agent(s2)
    cells = ccmpc.voronoi_cells(SQUARE, STARTS)
    step = agent.control(np.array([1.0, 0.0, -1.0, 0.0]), cells[1])
    assert step.safeguard in ("full", "relaxed") and step.confidence <= 0.999
    assert ccmpc.Agent().control(np.array([1.0, 0.0, -1.0, 0.0]), cells[1]).safeguard is None
    with pytest.raises(ValueError, match="safety_radius"):
        s2["controller.safety_radius"] = -1.0
