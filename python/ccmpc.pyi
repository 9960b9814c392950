"""Chance-constrained MPC for Voronoi-based multi-agent deployment: the Rust
reference implementation (crate `ccmpc`) from Python.

Every error of the crate is raised as ``ValueError`` with the crate's message
(file, field, value and what was expected). Arrays returned are
``numpy.float64`` unless stated otherwise. An array argument takes whatever
``numpy.asarray(x, dtype=numpy.float64)`` takes (lists, tuples, integer or
float32 arrays, non-contiguous views), with the same result as that float64
array; one numpy cannot convert raises the ``ValueError`` or ``TypeError``
of numpy naming the argument (``x_hat: could not convert str to a float64
array (...)``), one of the wrong shape a ``ValueError`` naming it and both
shapes, and a non-finite entry a ``ValueError`` naming it (``x_hat[2] = NaN
is not finite``; ``positions[0,1]`` in a 2-D array).
"""

from typing import Any, Dict, List, Tuple, Union

import numpy as np
import numpy.typing as npt

def alpha(dof: int, P: float) -> float:
    """alpha(dof, P), eq. (13): the P-quantile of the chi-squared law with
    ``dof`` degrees of freedom (99.6072330... for dof = 60, P = 0.999, §4.2).

    Raises ValueError for dof = 0 or P outside (0, 1)."""
    ...

def voronoi_cells(
    W_vertices: npt.ArrayLike, positions: npt.ArrayLike
) -> List[Dict[str, Any]]:
    """Every agent's Voronoi cell in the convex polygon ``W_vertices``
    (shape (k, 2), in order), eq. (6), for ``positions`` (shape (n, 2)).

    One dict per agent, in the order of ``positions``:
    ``agent`` (int), ``H`` (shape (s, 2), unit rows) and ``theta`` (shape
    (s,)) with the cell ``{x : H x <= theta}``, ``vertices`` (shape (v, 2),
    counter-clockwise), ``centre`` (shape (2,)) and ``radius`` (float) of its
    Chebyshev centre.

    Raises ValueError for arrays not of shape (k, 2), a region that is not a
    convex polygon, an agent outside it or two agents at one point."""
    ...

def model(
    A_C: npt.ArrayLike,
    B_C: npt.ArrayLike,
    C: npt.ArrayLike,
    T_s: float,
    layout: Tuple[int, int],
    Q: "npt.ArrayLike | None" = None,
    R: "npt.ArrayLike | None" = None,
) -> Dict[str, Any]:
    """The zero-order hold (2) at ``T_s`` of the continuous model (1)
    ``x' = A_C x + B_C u``, ``y = C x`` (shapes (n, n), (n, m), (p, n)), whose
    state is ``[x, x_1, y, x_2]`` with ``layout = (n1, n2)`` extra states
    after each coordinate (§2.2; (1, 1) for §4's ``[x, v_x, y, v_y]``).

    A dict of ``A``, ``B``, ``C``, ``Phi`` (the integral of exp(A_C t) over
    the period; ``B = Phi B_C``), ``T_s`` and ``layout``; given the LQE
    weights ``Q`` (n, n) and ``R`` (p, p), also the steady-state observer
    (3): ``L`` (the Kalman predictor gain, (n, p)), ``A_L = A - L C``,
    ``spectral_radius`` of ``A_L``, ``P`` (the filter Riccati solution) and
    the weights as ``Q_lqe``, ``R_lqe``.

    Raises ValueError, with the crate's message, for a shape or a layout
    that does not match, non-finite entries, ``(A_C, B_C)`` not controllable,
    ``(A_C, C)`` or ``(A, C)`` not observable, ``T_s <= 0``, only one of
    ``Q``, ``R``, or weights whose Riccati equation has no stabilising
    solution."""
    ...

def paper_model(
    T_s: float = 0.2,
    Q: "npt.ArrayLike | None" = None,
    R: "npt.ArrayLike | None" = None,
) -> Dict[str, Any]:
    """The model (18) of §4.1 as printed, at ``T_s``, and its observer (3)
    with the weights ``Q``, ``R`` (default: §4.2's prediction weights
    ``100 I_4``, ``I_2``): the dict of ``model``."""
    ...

def paper_lqe_weights(
    which: str = "prediction",
) -> Tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]:
    """§4.2's LQE weights ``(Q, R)``: ``"prediction"`` (the observer of the
    0.2 s model, ``100 I_4``, ``I_2``) or ``"fast"`` (the 1 ms observer of
    Fig. 1, ``10 I_4``, ``I_2``). Raises ValueError for another name."""
    ...

class Scenario:
    """A scenario of the closed loop: the §4.4 experiment (four quadrotors in
    a 20 m square, the CCMPC at 0.2 s, inner loops at 1 ms, a gust from 12 s
    to 20 s) and its variants, as in the crate's scenario files."""

    @staticmethod
    def from_toml(path_or_text: str) -> "Scenario":
        """Reads a scenario file (a path) or TOML text, checked as the crate
        checks it. Raises ValueError naming the file, the field and the
        value."""
        ...
    @staticmethod
    def from_dict(d: Dict[str, Any]) -> "Scenario":
        """A scenario from a dict of the scenario file's tables (as
        ``to_dict`` returns; its values may also be tuples, numpy arrays and
        numpy scalars), checked. Raises ValueError."""
        ...
    def to_dict(self) -> Dict[str, Any]:
        """The scenario's tables as a dict: edit it, then ``from_dict``."""
        ...
    @property
    def name(self) -> str:
        """The scenario's name."""
        ...
    def to_toml(self) -> str:
        """The scenario as the text of a scenario file (``from_toml`` reads
        it back as the same scenario)."""
        ...
    def __getitem__(self, path: str) -> Any:
        """A field by its dotted path: ``s["timing.duration"]``,
        ``s["agents.0.position"]`` (a copy; set it with ``s[path] = v``).
        Raises KeyError naming the fields that are there."""
        ...
    def __setitem__(self, path: str, value: Any) -> None:
        """Sets a field by its dotted path, ``s["timing.duration"] = 2.0``
        (the value may also be a tuple, a numpy array or a numpy scalar:
        ``s["agents.0.position"] = np.array([1.0, 1.0])``). The scenario is checked as ``from_dict`` checks it and left as it was
        if the value is refused: KeyError for a path that is not a field,
        ValueError for a value."""
        ...
    def run(self) -> Tuple[Dict[str, Union[npt.NDArray[Any], List[str]]], Dict[str, Any]]:
        """Runs the closed loop (the GIL released) and returns the trajectory
        and the summary.

        The trajectory has one entry per column of ``trajectory.csv``, one
        value per agent per outer step, in the order (t, agent): ``t``,
        ``x``, ``vx``, ``y``, ``vy``, ``z``, ``x_hat``, ``vx_hat``,
        ``y_hat``, ``vy_hat``, ``cx``, ``cy``, ``radius``, ``solve_us``
        (float64 arrays), ``agent`` (int64 array, 0-based) and ``status``
        (list of str). The summary is the dict of ``summary.json``; a run
        that stops mid-way returns what it simulated, with
        ``summary["stopped"]`` saying why (None for a complete run).

        Raises ValueError for a scenario the closed loop cannot be built
        from."""
        ...

class Step:
    """What one ``Agent.control`` step did (each array is made when read)."""

    @property
    def u(self) -> npt.NDArray[np.float64]:
        """The input applied, shape (m,)."""
        ...
    @property
    def references(self) -> npt.NDArray[np.float64]:
        """The inner loops' angle references [phi_ref, theta_ref] of u under the
        scenario's input_map (u itself under "linear"), shape (2,)."""
        ...
    @property
    def applied(self) -> str:
        """"optimal", "shifted_plan", "clipped_unconstrained", "softened" or
        (with the safeguard) "relaxed"."""
        ...
    @property
    def status(self) -> str:
        """The QP's outcome: "solved", "softened", "infeasible", ..."""
        ...
    @property
    def plan(self) -> "npt.NDArray[np.float64] | None":
        """The stacked plan U*, shape (m N_p,), or None."""
        ...
    @property
    def tightening(self) -> npt.NDArray[np.float64]:
        """The tightening b of (17), shape (s N_p,)."""
        ...
    @property
    def centre(self) -> npt.NDArray[np.float64]:
        """The cell's Chebyshev centre, shape (2,)."""
        ...
    @property
    def radius(self) -> float:
        """Its radius."""
        ...
    @property
    def solve_us(self) -> float:
        """The step's wall time, µs."""
        ...
    @property
    def safeguard(self) -> "str | None":
        """With controller.safeguard = "recursive": "full", "relaxed" or
        "softened" (docs/safety.md); None without the safeguard."""
        ...
    @property
    def confidence(self) -> "float | None":
        """With the safeguard, the confidence P_k of the step's plan; None
        without it."""
        ...

class Agent:
    """One agent's controller (the crate's DeploymentAgent): its CCMPC, its
    policies and its error moments, built as the closed loop of ``scenario``
    builds each agent (default: the §4.4 scenario). Under the extension
    ``controller.disturbance = "estimated"`` (offset-free, beyond the paper)
    the estimate is ``[x, v_x, y, v_y, d_x, d_y]`` (n = 6). Raises ValueError
    for a scenario the agent cannot be built from."""

    def __init__(self, scenario: "Scenario | None" = None) -> None: ...
    def control(
        self,
        x_hat: npt.ArrayLike,
        cell: Union[npt.ArrayLike, Dict[str, Any]],
        mu_d: "npt.ArrayLike | None" = None,
    ) -> "Step":
        """One control step from the estimate ``x_hat`` (shape (n,)) in the
        agent's cell (its (k, 2) vertices, or a dict of ``voronoi_cells``)
        under the known disturbance mean ``mu_d`` (shape (n,), default 0;
        under ``"estimated"`` the gust is in ``x_hat`` and ``mu_d`` stays 0).
        The agent's moments and last plan move on.

        Raises ValueError for arrays of the wrong shape, a cell that is not a
        convex polygon, or any error of the step."""
        ...
    def model(self) -> Dict[str, Any]:
        """The controller's prediction model (2) at the control period and its
        observer (3): the dict of ``model`` (``A``, ``B``, ``C``, ``Phi``,
        ``T_s``, ``layout``, ``L``, ``A_L``, ``spectral_radius``, ``P``), with
        the LQE weights ``Q_lqe``, ``R_lqe`` (absent under ``"estimated"``,
        whose augmented weights are the scenario's ``controller`` fields)."""
        ...
    @property
    def alpha(self) -> float:
        """alpha of the agent's controller, eq. (13)."""
        ...

def rust_control_seconds(
    agent: Agent,
    x_hat: npt.ArrayLike,
    cell: Union[npt.ArrayLike, Dict[str, Any]],
    iterations: int,
) -> float:
    """The mean wall time in seconds of ``iterations`` calls, in Rust, of the
    step that ``Agent.control`` wraps, with the same inputs: the baseline of
    ``python/benches/bench_control.py``. The agent's state moves on."""
    ...

class TrialSpec:
    """One trial of a campaign (extension beyond the paper): the campaign
    seed, the fleet (its scenario included), the policy cell and the trial's
    index. Picklable (as its JSON form), so it can be sent to any worker:
    ``run_trial(spec)`` there gives the row the Rust runner gives."""

    @staticmethod
    def from_json(text: str) -> "TrialSpec":
        """The spec of ``to_json``'s text. Raises ValueError."""
        ...
    def to_json(self) -> str:
        """The spec as JSON text."""
        ...
    @property
    def fleet(self) -> int:
        """The fleet's index in the campaign."""
        ...
    @property
    def trial(self) -> int:
        """The trial's index in its cell."""
        ...
    @property
    def policy(self) -> Dict[str, str]:
        """The policy cell: ``tightening``, ``infeasible``, ``disturbance``,
        ``safeguard``, ``input_map``."""
        ...

class Campaign:
    """A Monte Carlo campaign file (extension beyond the paper; the crate's
    ``docs/campaigns.md``): fleets × a grid of policies × seeded trials."""

    @staticmethod
    def from_toml(path_or_text: str) -> "Campaign":
        """Reads a campaign file (a path; its scenario files relative to it)
        or TOML text (scenario files relative to the current folder).
        Raises ValueError naming the file, the field and the value."""
        ...
    @property
    def name(self) -> str:
        """The campaign's name."""
        ...
    @property
    def seed(self) -> int:
        """The campaign seed."""
        ...
    @property
    def trials_per_cell(self) -> int:
        """Trials per cell (fleet × policy)."""
        ...
    def trials(self, trials_per_cell: Union[int, None] = None) -> List[TrialSpec]:
        """Every trial, in the campaign's order (fleet, cell, trial), at
        the campaign's trials per cell or ``trials_per_cell``."""
        ...
    def summarize(
        self, rows: Any, trials_per_cell: Union[int, None] = None
    ) -> Tuple[Dict[str, Any], str]:
        """The summary of ``rows`` (an iterable of ``run_trial``'s dicts, in
        any order; a trial's first row counts): the dict of the runner's
        ``summary.json`` and the text of its ``summary.md``. Raises
        ValueError for a row that is not one, or of another campaign."""
        ...
    def run(self, out: str, trials_per_cell: Union[int, None] = None) -> None:
        """Runs the campaign with the Rust runner into the folder ``out``
        (``trials.csv``, ``summary.json``, ``summary.md``) on all cores.
        Raises ValueError if ``out/trials.csv`` exists."""
        ...

def run_trial(spec: TrialSpec) -> Dict[str, Any]:
    """Runs one trial, the GIL released: its row of ``trials.csv`` as a
    dict, the columns in the file's order (None for an empty cell). A trial
    that fails is a row with its reason, not an exception."""
    ...
