"""Array arguments take whatever `np.asarray(x, dtype=np.float64)` takes
(lists, tuples, integer and float32 arrays, non-contiguous views), with the
same results as that float64 array and the same checks, each refusal naming
the argument."""

import pathlib

import numpy as np
import pytest

import ccmpc
from test_ccmpc import _section_4_continuous

REPO = pathlib.Path(__file__).resolve().parents[2]
SQUARE = np.array([[-10.0, -10.0], [10.0, -10.0], [10.0, 10.0], [-10.0, 10.0]])
STARTS = np.array([[1.0, 1.0], [1.0, -1.0], [-1.0, 1.0], [-1.0, -1.0]])
X_HAT = np.array([1.0, 0.0, -1.0, 0.0])


def strided(a):
    """`a` as a non-contiguous view: every other column (or entry) of a
    wider array, the others garbage."""
    a = np.asarray(a)
    wide = np.full(a.shape[:-1] + (2 * a.shape[-1],), 1e300)
    wide[..., ::2] = a
    view = wide[..., ::2]
    assert not view.flags.c_contiguous and not view.flags.f_contiguous
    return view


def transposed(a):
    """`a` as the transpose of its transpose in memory (Fortran order, not C)."""
    view = np.ascontiguousarray(np.asarray(a).T).T
    assert not view.flags.c_contiguous
    return view


def variants(a):
    """`a` as a list, a tuple, float32, non-contiguous views, big-endian and,
    where its entries are integers, int64."""
    a = np.asarray(a, dtype=np.float64)
    out = {
        "list": a.tolist(),
        "tuple": tuple(map(tuple, a)) if a.ndim == 2 else tuple(a.tolist()),
        "float32": a.astype(np.float32),
        "strided": strided(a),
        "big-endian": a.astype(">f8"),
    }
    if a.ndim == 2:
        out["transposed"] = transposed(a)
    if (a == np.round(a)).all():
        out["int64"] = a.astype(np.int64)
        out["int list"] = a.astype(np.int64).tolist()
    return out


def assert_same_cells(got, want):
    assert len(got) == len(want)
    for g, w in zip(got, want):
        assert g.keys() == w.keys()
        for key in w:
            np.testing.assert_array_equal(g[key], w[key], err_msg=key)


def test_the_issue_s_example_is_taken():
    cells = ccmpc.voronoi_cells([[0, 0], [1, 0], [1, 1]], [[0.5, 0.2]])
    want = ccmpc.voronoi_cells(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]),
                               np.array([[0.5, 0.2]]))
    assert_same_cells(cells, want)
    assert_same_cells(ccmpc.voronoi_cells(np.array([[0, 0], [1, 0], [1, 1]]),
                                          np.array([[0.5, 0.2]])), want)


@pytest.mark.parametrize("kind", sorted(variants(SQUARE)))
def test_voronoi_cells_take_any_array_like(kind):
    want = ccmpc.voronoi_cells(SQUARE, STARTS)
    assert_same_cells(ccmpc.voronoi_cells(variants(SQUARE)[kind], STARTS), want)
    assert_same_cells(ccmpc.voronoi_cells(SQUARE, variants(STARTS)[kind]), want)
    # Values that float32 rounds: the result is that of the float64 array
    # numpy makes of them.
    points = np.array([[0.1, 0.3], [-2.7, 4.9]])
    for p in variants(points).values():
        assert_same_cells(ccmpc.voronoi_cells(SQUARE, p),
                          ccmpc.voronoi_cells(SQUARE, np.asarray(p, dtype=np.float64)))


def _step(x_hat, cell, mu_d=None):
    step = ccmpc.Agent().control(x_hat, cell, mu_d)
    return step.u, step.plan, step.centre


def _assert_same_step(got, want):
    for g, w in zip(got, want):
        np.testing.assert_array_equal(g, w)


@pytest.mark.parametrize("kind", sorted(variants(X_HAT)))
def test_agent_control_takes_any_array_like(kind):
    cell = ccmpc.voronoi_cells(SQUARE, STARTS)[1]
    vertices = cell["vertices"]
    want = _step(X_HAT, cell)
    # The estimate, the cell as its vertices, the cell's dict's vertices and
    # the disturbance mean, each in turn.
    _assert_same_step(_step(variants(X_HAT)[kind], cell), want)
    _assert_same_step(_step(X_HAT, variants(vertices)[kind]), want)
    _assert_same_step(_step(X_HAT, {**cell, "vertices": variants(vertices)[kind]}), want)
    mu_d = np.array([0.0, 1.0, 0.0, -1.0])
    _assert_same_step(_step(X_HAT, cell, variants(mu_d)[kind]), _step(X_HAT, cell, mu_d))
    # Values that float32 rounds: the result of numpy's float64 array.
    x = np.array([1.1, 0.3, -0.7, 0.2])
    if kind in variants(x):
        x_variant = variants(x)[kind]
        _assert_same_step(_step(x_variant, cell),
                          _step(np.asarray(x_variant, dtype=np.float64), cell))


def test_the_cached_cell_is_the_same_cell_in_any_form():
    # A cell given again as a list is the same cell (no new polygon needed):
    # the agent's steps from the same state agree with a float64-only agent's.
    cells = ccmpc.voronoi_cells(SQUARE, STARTS)
    a, b = ccmpc.Agent(), ccmpc.Agent()
    for cell in [cells[1], cells[1]["vertices"].tolist(), cells[0]["vertices"].astype(np.float32)]:
        want = b.control(X_HAT, cell if isinstance(cell, dict) else np.asarray(cell, dtype=np.float64))
        got = a.control(X_HAT.tolist(), cell)
        np.testing.assert_array_equal(got.u, want.u)
        np.testing.assert_array_equal(got.centre, want.centre)


def test_the_rust_baseline_takes_any_array_like():
    agent = ccmpc.Agent(ccmpc.Scenario.from_toml("[controller]\nqp_backend = \"active_set\"\n"))
    cell = ccmpc.voronoi_cells(SQUARE, STARTS)[1]
    seconds = ccmpc.rust_control_seconds(agent, [1, 0, -1, 0], cell["vertices"].tolist(), 3)
    assert 0.0 < seconds < 1.0


def _assert_same_dict(got, want):
    assert got.keys() == want.keys()
    for key in want:
        np.testing.assert_array_equal(got[key], want[key], err_msg=key)


@pytest.mark.parametrize("kind", sorted(variants(np.eye(2))))
def test_model_takes_any_array_like(kind):
    A_C, B_C, C = _section_4_continuous()
    Q, R = 100.0 * np.eye(4), np.eye(2)
    v = lambda a: variants(a).get(kind, variants(a)["list"])  # noqa: E731
    f64 = lambda a: np.asarray(a, dtype=np.float64)  # noqa: E731
    # Each argument in turn; the reference is the model of the float64 array
    # numpy makes of it (B_C in float32 is 9.81 rounded).
    for i in range(5):
        args = [A_C, B_C, C, Q, R]
        args[i] = v(args[i])
        want = ccmpc.model(*map(f64, args[:3]), 0.2, (1, 1), f64(args[3]), f64(args[4]))
        got = ccmpc.model(args[0], args[1], args[2], 0.2, (1, 1), Q=args[3], R=args[4])
        _assert_same_dict(got, want)
    _assert_same_dict(ccmpc.model(A_C, B_C, C, 0.2, (1, 1), v(Q), v(R)),
                      ccmpc.model(A_C, B_C, C, 0.2, (1, 1), Q, R))
    _assert_same_dict(ccmpc.paper_model(0.2, v(Q), v(R)), ccmpc.paper_model(0.2, Q, R))


def test_a_non_finite_entry_of_a_vector_is_named_by_its_index():
    cell = ccmpc.voronoi_cells(SQUARE, STARTS)[1]
    for x_hat in [np.array([1.0, 0.0, np.nan, 0.0]), [1.0, 0.0, float("nan"), 0.0]]:
        with pytest.raises(ValueError, match=r"^x_hat\[2\] = NaN is not finite$"):
            ccmpc.Agent().control(x_hat, cell)
    with pytest.raises(ValueError, match=r"^mu_d\[1\] = inf is not finite$"):
        ccmpc.Agent().control(X_HAT, cell, [0.0, np.inf, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"^x_hat\[0\] = -inf is not finite$"):
        ccmpc.rust_control_seconds(ccmpc.Agent(), [-np.inf, 0, 0, 0], cell, 1)
    # A 2-D array's entry keeps its row and column.
    with pytest.raises(ValueError, match=r"^positions\[0,1\] = NaN is not finite$"):
        ccmpc.voronoi_cells(SQUARE, [[1.0, np.nan]])
    A_C, B_C, C = _section_4_continuous()
    A_C[0, 1] = np.nan
    with pytest.raises(ValueError, match=r"^A_C\[0,1\] = NaN is not finite$"):
        ccmpc.model(A_C.tolist(), B_C, C, 0.2, (1, 1))


def test_shapes_are_checked_whatever_the_input():
    cell = ccmpc.voronoi_cells(SQUARE, STARTS)[1]
    with pytest.raises(ValueError, match=r"^x_hat has shape \(3,\), expected \(4,\)$"):
        ccmpc.Agent().control([1, 0, 0], cell)
    with pytest.raises(ValueError, match=r"^x_hat has shape \(2, 2\), expected \(4,\)$"):
        ccmpc.Agent().control(np.zeros((2, 2)), cell)
    with pytest.raises(ValueError, match=r"^x_hat has shape \(\), expected \(4,\)$"):
        ccmpc.Agent().control(1.0, cell)
    with pytest.raises(ValueError, match=r"^positions has shape \(2, 3\), expected \(k, 2\)$"):
        ccmpc.voronoi_cells(SQUARE, [[0, 0, 0], [1, 1, 1]])
    with pytest.raises(ValueError, match=r"^positions has shape \(2,\), expected \(k, 2\)$"):
        ccmpc.voronoi_cells(SQUARE, [1.0, 1.0])
    with pytest.raises(ValueError, match=r"^cell has shape \(4, 3\), expected \(k, 2\)$"):
        ccmpc.Agent().control(X_HAT, np.zeros((4, 3)).tolist())
    A_C, B_C, C = _section_4_continuous()
    with pytest.raises(ValueError, match=r"^A_C has shape \(4,\), expected a 2-D array$"):
        ccmpc.model([0, 1, 0, 0], B_C, C, 0.2, (1, 1))


def test_an_argument_numpy_cannot_convert_is_named():
    cell = ccmpc.voronoi_cells(SQUARE, STARTS)[1]
    with pytest.raises(ValueError, match=r"^x_hat: could not convert str to a float64 array "
                                         r"\(could not convert string to float: 'abc'\)$"):
        ccmpc.Agent().control("abc", cell)
    with pytest.raises(ValueError, match=r"^x_hat: could not convert list to a float64 array"):
        ccmpc.Agent().control([1.0, [2.0, 3.0], 0.0, 0.0], cell)
    with pytest.raises(TypeError, match=r"^cell: could not convert object to a float64 array"):
        ccmpc.Agent().control(X_HAT, object())
    with pytest.raises(TypeError, match=r"^cell: could not convert dict to a float64 array"):
        ccmpc.Agent().control(X_HAT, {"vertices": {"a": 1}})
    with pytest.raises(ValueError, match="vertices"):
        ccmpc.Agent().control(X_HAT, {"H": cell["H"]})
    with pytest.raises(ValueError, match=r"^W_vertices: could not convert str"):
        ccmpc.voronoi_cells("square", STARTS)
    with pytest.raises(TypeError, match=r"^R: could not convert dict to a float64 array"):
        ccmpc.paper_model(0.2, np.eye(4), {"R": 1})
    # numpy's own exception is the cause.
    with pytest.raises(ValueError) as info:
        ccmpc.voronoi_cells(SQUARE, [["a", "b"]])
    assert str(info.value).startswith("positions: could not convert list")
    assert isinstance(info.value.__cause__, ValueError)


def test_scenario_fields_take_numpy_values():
    s = ccmpc.Scenario.from_toml(str(REPO / "scenarios" / "paper.toml"))
    s["agents.1.position"] = np.array([2.0, -2.0])
    assert s["agents.1.position"] == [2.0, -2.0]
    s["agents.1.position"] = np.array([3, -3])
    assert s["agents.1.position"] == [3.0, -3.0]
    s["agents.1.position"] = (1.5, -1.5)
    assert s["agents.1.position"] == [1.5, -1.5]
    s["timing.duration"] = np.float32(2.0)
    assert s["timing.duration"] == 2.0
    d = s.to_dict()
    d["agents"][0]["position"] = np.array([4.0, 4.0])
    d["timing"]["duration"] = np.int64(3)
    s2 = ccmpc.Scenario.from_dict(d)
    assert s2["agents.0.position"] == [4.0, 4.0] and s2["timing.duration"] == 3.0
    with pytest.raises(ValueError, match=r"^agents.1.position: .*not JSON compliant"):
        s["agents.1.position"] = np.array([np.nan, 0.0])
    with pytest.raises(ValueError, match=r"^timing.duration: .*Object of type object"):
        s["timing.duration"] = object()
    assert s["agents.1.position"] == [1.5, -1.5]
