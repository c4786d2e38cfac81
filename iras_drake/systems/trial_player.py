"""LeafSystem that plays one trial's plan: what the operator intends and the trial's signals.

The plan of a trial (the trainee's intended joint path, the tools, the footswitch and the
ground-truth labels) changes from trial to trial while the Diagram stays built. It lives in the
Context (an abstract parameter), not in the system: a fresh context plays the default plan, and
two contexts of one Diagram can play two plans side by side.

Outputs (functions of time and the plan only): ``intended_state`` (20: q then v, project order;
rad, m, rad/s, m/s) and ``signals`` (6: subtask, primitive left / right, tool_id left / right,
footswitch; held between the plan's frames; -1 for an unknown label).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector
from pydrake.trajectories import PiecewisePolynomial

from iras_drake.conventions import N_JOINTS
from iras_drake.errors import ConfigError
from iras_drake.systems.base import LeafSystem
from iras_drake.trainer.trajectory import piecewise_value_into

#: Rows of the ``signals`` output.
SIGNALS = ("subtask", "primitive_left", "primitive_right", "tool_left", "tool_right", "footswitch")


def joint_spline(t, q) -> PiecewisePolynomial:
    """The one joint-path spline of the project: a C2 cubic through the samples ``q`` (N, k) at
    ``t`` (N, s) with zero end velocities; with fewer than three samples, a straight line."""
    t = np.asarray(t, float)
    q = np.asarray(q, float).reshape(t.size, -1)
    if t.size < 3:
        return PiecewisePolynomial.FirstOrderHold(t, q.T)
    z = np.zeros(q.shape[1])
    return PiecewisePolynomial.CubicWithContinuousSecondDerivatives(t, q.T, z, z)


def held(t, values) -> PiecewisePolynomial:
    """Zero-order hold of ``values`` (N, k) from each time ``t`` (N, s) on; the last is held on."""
    t = np.asarray(t, float).ravel()
    v = np.asarray(values, float).reshape(t.size, -1)
    tt = np.append(t, t[-1] + 1.0)
    return PiecewisePolynomial.ZeroOrderHold(tt, np.vstack([v, v[-1:]]).T)


@dataclass(frozen=True)
class TrialPlan:
    """One trial's plan: ``intent`` (a joint path, 10 rows; evaluated with its derivative) and
    ``signals`` (a held 6-row trajectory, see :data:`SIGNALS`)."""

    intent: PiecewisePolynomial
    signals: PiecewisePolynomial

    @staticmethod
    def of(t, q, tools=None, footswitch=None, subtask=None, primitive=None,
           path: PiecewisePolynomial | None = None) -> TrialPlan:
        """A plan from samples: joints ``q`` (N, 10) at ``t`` (N, s) through :func:`joint_spline`
        (or the given ``path``), and per-sample signals (defaults: tools (0, 1), released, no labels)."""
        t = np.asarray(t, float)
        n = t.size
        tools = np.tile([0.0, 1.0], (n, 1)) if tools is None else np.asarray(tools, float).reshape(n, 2)
        foot = np.zeros(n) if footswitch is None else np.asarray(footswitch, float).reshape(n)
        sub = -np.ones(n) if subtask is None else np.asarray(subtask, float).reshape(n)
        prim = -np.ones((n, 2)) if primitive is None else np.asarray(primitive, float).reshape(n, 2)
        values = np.column_stack([sub, prim, tools, foot])
        return TrialPlan(path if path is not None else joint_spline(t, q), held(t, values))

    @staticmethod
    def of_trial(trial) -> TrialPlan:
        """The plan of a recorded or synthetic trial (its joints, tools, footswitch, labels),
        with its time shifted to start at 0."""
        t = trial.time - trial.time[0]
        return TrialPlan.of(t, trial.measured_js, trial.tool_id, trial.footswitch.astype(float),
                            trial.subtask, trial.primitive)

    @staticmethod
    def still(q0) -> TrialPlan:
        """Holding ``q0`` (10) for ever."""
        q = np.vstack([q0, q0])
        return TrialPlan.of(np.array([0.0, 1.0]), q)


class TrialPlayer(LeafSystem):
    """Plays the :class:`TrialPlan` held in the context; see the module docstring."""

    def __init__(self, default: TrialPlan) -> None:
        super().__init__()
        self._plan = self.DeclareAbstractParameter(AbstractValue.Make(_Compiled(default)))
        deps = {self.time_ticket(), self.all_parameters_ticket()}
        self.DeclareVectorOutputPort("intended_state", BasicVector(2 * N_JOINTS), self._calc_intent,
                                     prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("signals", BasicVector(len(SIGNALS)), self._calc_signals,
                                     prerequisites_of_calc=deps)

    def set_plan(self, context, plan: TrialPlan) -> None:
        """Play ``plan`` in ``context`` (this system's own context)."""
        context.get_mutable_abstract_parameter(int(self._plan)).set_value(_Compiled(plan))

    def plan(self, context) -> TrialPlan:
        """The plan ``context`` plays."""
        return context.get_abstract_parameter(int(self._plan)).get_value().plan

    def _calc_intent(self, context, output) -> None:
        c = context.get_abstract_parameter(int(self._plan)).get_value()
        t = context.get_time()
        # the path and its derivative as Drake evaluates them, in one compiled call
        piecewise_value_into(*c.intent.arrays(t), t, output.get_mutable_value())

    def _calc_signals(self, context, output) -> None:
        c = context.get_abstract_parameter(int(self._plan)).get_value()
        t = context.get_time()
        piecewise_value_into(*c.signals.arrays(t), t, output.get_mutable_value())


def as_arrays(*paths: PiecewisePolynomial, segments: range | None = None,
              breaks: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Column-vector piecewise polynomials on the same breaks as ``(breaks, coefficients,
    degree)`` for :func:`~iras_drake.trainer.trajectory.piecewise_value_into`, their rows
    stacked in order: breaks (S + 1,), coefficients (S, R, K) in ascending powers, degree (S, R);
    ``segments``: only these (consecutive) segments (default: all); ``breaks``: the paths' breaks
    when the caller has them already (they are then not read out of Drake, nor compared)."""
    if breaks is None:
        breaks = np.asarray(paths[0].get_segment_times(), float)
        for p in paths[1:]:
            if not np.array_equal(np.asarray(p.get_segment_times(), float), breaks):
                raise ValueError("as_arrays: the paths' breaks differ")
    segments = range(paths[0].get_number_of_segments()) if segments is None else segments
    rows = []
    for i in segments:  # one polynomial matrix per path and segment (each read costs a Drake call)
        seg = []
        for p in paths:
            m = p.getPolynomialMatrix(i)
            seg.extend(m[r, 0].GetCoefficients() for r in range(m.shape[0]))
        rows.append(seg)
    k = max(len(c) for seg in rows for c in seg)
    coefficients = np.zeros((len(rows), len(rows[0]), k))
    degree = np.zeros((len(rows), len(rows[0])), dtype=np.int64)
    for i, seg in enumerate(rows):
        for r, c in enumerate(seg):
            coefficients[i, r, :len(c)] = c
            degree[i, r] = len(c) - 1
    return breaks[segments.start:segments.stop + 1], coefficients, degree


class _Blocks:
    """:func:`as_arrays` of piecewise polynomials on one set of breaks, read out of Drake a block of
    :data:`BLOCK` segments at a time, as the time reaches them (a trial's plan has thousands of
    segments, each read a Drake call per path, and a trial cut short needs a few of them)."""

    BLOCK = 128

    def __init__(self, *paths: PiecewisePolynomial) -> None:
        self._paths = paths
        self._breaks = np.asarray(paths[0].get_segment_times(), float)
        self._n = paths[0].get_number_of_segments()
        self._lo = self._hi = 0.0  # the cached block covers [lo, hi), +-inf at the ends
        self._arrays: tuple | None = None

    def arrays(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``as_arrays`` of the paths for the block of segments that holds time ``t`` (s)."""
        if self._arrays is None or not (self._lo <= t < self._hi):
            i = min(max(int(np.searchsorted(self._breaks, t, side="right")) - 1, 0), self._n - 1)
            start = (i // self.BLOCK) * self.BLOCK
            stop = min(start + self.BLOCK, self._n)
            self._arrays = as_arrays(*self._paths, segments=range(start, stop), breaks=self._breaks)
            self._lo = -np.inf if start == 0 else float(self._breaks[start])
            self._hi = np.inf if stop == self._n else float(self._breaks[stop])
        return self._arrays


class _Compiled:
    """A plan with its velocity path precomputed, and the arrays of its intent (path and velocity)
    and of its signals for the per-step outputs (what the context holds; the arrays are a pure
    cache of the plan, read as the trial reaches them: :class:`_Blocks`)."""

    def __init__(self, plan: TrialPlan) -> None:
        # the compiled outputs read exactly these rows (a plan built by TrialPlan.of has them)
        for name, path, rows in (("intent", plan.intent, N_JOINTS), ("signals", plan.signals, len(SIGNALS))):
            if path.rows() != rows or path.cols() != 1:
                raise ConfigError(f"a trial plan's {name} must be a column of {rows} rows",
                                  field=f"TrialPlan.{name}", value=f"{path.rows()} x {path.cols()}")
        self.plan = plan
        self.velocity = plan.intent.derivative(1)
        self.intent = _Blocks(plan.intent, self.velocity)
        self.signals = _Blocks(plan.signals)

    def __copy__(self):  # contexts are cloned; the plan itself is immutable
        return self

    def __deepcopy__(self, memo):
        return self
