"""The friction experiment of 3.4.2 on the built Diagram (``friction_id`` mode).

:func:`run_friction_method` runs the experiment for one compensation method;
:func:`run_friction_experiment` runs all methods, fits eq 3.17 and computes the figures of merit.
Each stroke is one fresh context of the same Diagram: the stroke (the user's intent) is the
context's plan and the rendered level the haptic source's value in that context.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from iras_drake.control.force_control import axis_radii
from iras_drake.conventions import N_ARM_JOINTS, N_JOINTS
from iras_drake.diagram import EXPERIMENT_START, BuiltDiagram, TrialPlan, build_diagram
from iras_drake.progress import bar
from iras_drake.systems.force_controller import wrench_to_joint
from iras_drake.trainer.friction_id import FrictionSamples, intended_motion, stroke_speeds

#: Joint index of each experiment axis (pitch on the left arm, yaw on the right arm).
EXPERIMENT_JOINT = {"pitch": 0, "yaw": N_ARM_JOINTS + 1}




def experiment_speeds(cfg, axis: str) -> np.ndarray:
    """Target speeds (levels, reps) of one axis; the same for every method (paired comparison)."""
    rng = np.random.default_rng([cfg.seed, list(EXPERIMENT_JOINT).index(axis)])
    return stroke_speeds(len(cfg.levels_n), cfg.repetitions, cfg.v_min_mps, cfg.v_max_mps,
                         cfg.speed_jitter, rng)


def run_friction_method(built: BuiltDiagram, progress: bool = True) -> dict[str, FrictionSamples]:
    """The 3.4.2 experiment on a diagram built for ``friction_id`` (its compensation method).

    Per level and repetition one simulation: the left handle pushed along pitch and the right one
    along yaw, both against the level's output, each at its own target speed. Returns the
    samples per axis (speeds m/s at the contact, forces N at the contact).
    """
    scenario = built.scenario
    cfg = scenario.mode.experiment
    hand_cfg = scenario.hand
    model = built.parts.station.model
    radii = axis_radii(scenario.compensation.axes())
    fdes_in = built.diagram.GetInputPort("haptic_force_desired")  # the level's output (N per axis)
    logs = built.loggers
    dt_log = 1.0 / scenario.logging.rate_hz
    speeds = {ax: experiment_speeds(cfg, ax) for ax in cfg.axes}
    t_total = cfg.ramp_s + cfg.settle_s + cfg.steady_s
    t_grid = np.arange(0.0, t_total + 1e-9, 0.002)
    every = max(1, int(round(cfg.sample_period_s / dt_log)))
    t_first = 0.0 if cfg.record_ramp else cfg.ramp_s + cfg.settle_s
    out = {ax: [] for ax in cfg.axes}
    n_runs = len(cfg.levels_n) * cfg.repetitions
    q0 = EXPERIMENT_START.copy()
    # the hand spring about each pushed joint at the start pose (for the pre-load)
    k_joint = {}
    for ax, j in EXPERIMENT_JOINT.items():
        s = q0[(j // N_ARM_JOINTS) * N_ARM_JOINTS + 3] - hand_cfg.handle_offset_m
        k_joint[ax] = hand_cfg.stiffness * s * s
    runs = bar(n_runs, f"friction-id [{scenario.compensation.method}]", unit="stroke",
               enabled=None if progress else False)
    for li, level in enumerate(cfg.levels_n):
        for rep in range(cfg.repetitions):
            f_des = np.zeros(N_JOINTS)
            q_int = np.tile(q0, (t_grid.size, 1))
            for ax in cfg.axes:
                j = EXPERIMENT_JOINT[ax]
                r = radii[j]
                pos, _ = intended_motion(t_grid, speeds[ax][li, rep], cfg.ramp_s)
                q_int[:, j] += level * r / k_joint[ax] + pos / r
                f_des[j] = -level
            stroke = PiecewisePolynomial.FirstOrderHold(t_grid, q_int.T)
            ctx = built.create_context(TrialPlan.of(t_grid, q_int, path=stroke), q0=q0)
            fdes_in.FixValue(ctx, f_des)
            sim = built.simulator(ctx)
            sim.Initialize()
            sim.AdvanceTo(t_total)
            st = logs["state"].FindLog(ctx)
            wr = logs["handle_wrench"].FindLog(ctx)
            t = st.sample_times()
            x = st.data().T
            w = wr.data().T
            n = min(len(t), len(w))
            acc = np.gradient(x[:n, N_JOINTS:], t[:n], axis=0)
            keep = np.flatnonzero(t[:n] >= t_first + dt_log)[::every]
            keep = keep[(keep > 0) & (keep < n - 1)]
            for ax in cfg.axes:
                j = EXPERIMENT_JOINT[ax]
                r = radii[j]
                v_c = x[keep, N_JOINTS + j] * r
                fr = np.empty(keep.size)
                for i, k in enumerate(keep):
                    q = x[k, :N_JOINTS]
                    tau_hand = wrench_to_joint(q, w[k], hand_cfg.handle_offset_m)
                    meas = tau_hand[j] / r
                    inertial = (model.mass_matrix(q)[j] @ acc[k]) / r if cfg.record_ramp else 0.0
                    fr[i] = meas - level - inertial
                out[ax].append(FrictionSamples(v_c, np.full(keep.size, level), fr,
                                               np.full(keep.size, li), np.full(keep.size, rep)))
            runs.update()
    runs.close()
    return {ax: FrictionSamples.concat(parts) for ax, parts in out.items()}


def friction_scenario(scenario, method: str, fits: dict | None = None):
    """A copy of ``scenario`` with ``compensation.method = method`` and, if given, the identified
    eq 3.17 parameters (``fits``: axis -> StribeckParams) for the compensation."""
    kw = {"method": method}
    if fits:
        kw.update({ax: dataclasses.replace(p, radius_m=getattr(scenario.compensation, ax).radius_m)
                   for ax, p in fits.items()})
        kw["params_file"] = None
    comp = dataclasses.replace(scenario.compensation, **kw)
    return dataclasses.replace(scenario, compensation=comp)


@dataclasses.dataclass
class FrictionExperimentResult:
    """Everything the 3.4.2 experiment produced: samples, surfaces, fits and figures of merit."""

    samples: dict  # method -> axis -> FrictionSamples
    surfaces: dict  # method -> axis -> BinnedSurface
    fits: dict  # axis -> FitResult
    truth: dict  # axis -> StribeckParams of the plant
    metrics: dict  # axis -> {...} (JSON-ready)


def run_friction_experiment(scenario, progress: bool = True, compensation_params: dict | None = None
                            ) -> FrictionExperimentResult:
    """All methods of the scenario's experiment (``mode.experiment``): identify with ``none``,
    fit eq 3.17, then run the compensated methods with the identified parameters; volume
    reduction and maximum residual per method and axis (3.4.2), fit statistics (Table 3-3), fit
    error against the plant's truth.

    ``compensation_params`` (axis -> StribeckParams) makes the compensated runs use those instead
    of this run's fit (e.g. a model identified before the friction changed with wear)."""
    from iras_drake.trainer.friction_id import (
        bin_samples,
        fit_eq317,
        max_residual,
        rms_vs_truth,
        surface_volume,
        volume_reduction_pct,
    )

    cfg = scenario.mode.experiment
    truth_axes = scenario.plant.friction.per_arm()
    truth = {"pitch": truth_axes[0], "yaw": truth_axes[1]}
    samples, surfaces, fits = {}, {}, {}
    order = ["none"] + [m for m in cfg.methods if m != "none"]
    for method in order:
        params = compensation_params or {ax: f.params for ax, f in fits.items()}
        sc = friction_scenario(scenario, method, params)
        built = build_diagram(sc)
        samples[method] = run_friction_method(built, progress=progress)
        surfaces[method] = {ax: bin_samples(s, cfg.levels_n, cfg.bin_width_mps, cfg.v_max_mps)
                            for ax, s in samples[method].items()}
        if method == "none":
            for ax, s in samples[method].items():
                fits[ax] = fit_eq317(s, fit_v_s=cfg.fit_v_s, v_min=cfg.fit_v_min_mps,
                                     radius_m=truth[ax].radius_m)
    metrics = {}
    for ax in cfg.axes:
        base = surfaces["none"][ax]
        rms = rms_vs_truth(fits[ax].params, truth[ax], cfg.levels_n, base.v_centers)
        m = {"fit": fits[ax].to_json(), "fit_rms_error_vs_truth_N": rms,
             "truth": {k: float(getattr(truth[ax], k)) for k in ("mu_e", "a2", "a1", "a0", "v_s")},
             "none": {"volume_n2_m_per_s": surface_volume(base), "max_residual_N": max_residual(base)}}
        for method in order[1:]:
            s = surfaces[method][ax]
            m[method] = {"volume_reduction_pct": volume_reduction_pct(base, s),
                         "max_residual_N": max_residual(s)}
        metrics[ax] = m
    return FrictionExperimentResult(samples, surfaces, fits, truth, metrics)


__all__ = ["EXPERIMENT_JOINT", "EXPERIMENT_START", "FrictionExperimentResult", "experiment_speeds",
           "friction_scenario", "run_friction_experiment", "run_friction_method"]
