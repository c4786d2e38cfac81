"""``iras friction-id``: the friction identification experiment of thesis 3.4.2 on the simulated trainer."""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

from iras_drake.conventions import output_dir
from iras_drake.errors import ConfigError

NAME = "friction-id"
HELP = "Identify the pitch/yaw friction (eq 3.17) and measure the residual with each compensation method."
DESCRIPTION = """\
The 3.4.2 experiment on the simulated trainer: the simulated user pushes the left handle along
pitch and the right one along yaw against haptic outputs (default 1-7 N in 1 N steps) at contact
velocities of 0-0.125 m/s (60 mm arcs), 50 strokes per level. Friction = measured force - desired
output (minus the model's inertia force while the handle accelerates). Eq 3.17 is fitted by
nonlinear least squares (scipy) and printed with R^2, adjusted R^2 and RMSE (Table 3-3); the same
experiment is repeated with each compensation method using the fitted parameters, and the drop of
the volume under the mean friction surface and the largest mean residual are reported (3.4.2).

Writes to --out: fig_3_11_<axis>.png (mean friction vs velocity per level, std bars),
fig_3_12_<axis>.png (fitted surface over the measurements), fig_3_13_<axis>_<method>.png (residual
with compensation), friction_fit.json (the fitted parameters; use it as compensation.params_file)
and friction_id.json (all figures and the binned surfaces). Units: N, m/s, N*(m/s)*N for volumes.
"""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of ``iras friction-id``."""
    parser.add_argument("--scenario", default=None,
                        help="scenario YAML (default: diagrams/friction_identification.yaml)")
    parser.add_argument("--reps", type=int, default=None, help="repetitions per output level (default 50)")
    parser.add_argument("--levels", type=float, nargs="+", default=None,
                        help="haptic output levels, N (default 1 2 3 4 5 6 7)")
    parser.add_argument("--axes", nargs="+", choices=["pitch", "yaw"], default=None,
                        help="axes to measure (default: pitch yaw)")
    parser.add_argument("--methods", nargs="+", choices=["none", "motion_based", "dob"], default=None,
                        help="compensation methods ('none' is the identification run; default all)")
    parser.add_argument("--seed", type=int, default=None, help="random seed of the stroke speeds")
    parser.add_argument("--out", default=str(output_dir("friction_id")),
                        help="output folder for plots and JSON (default: %(default)s)")
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    parser.add_argument("--json", action="store_true", help="print one JSON object with the figures")


def _config(args):
    from iras_drake.control.config import FrictionIdConfig
    from iras_drake.scenario import load_scenario, scenarios_dir

    path = Path(args.scenario) if args.scenario else scenarios_dir() / "friction_identification.yaml"
    scenario = load_scenario(path)
    if scenario.kind != "friction_id":
        raise ConfigError(f"scenario {str(path)!r}: mode.kind = {scenario.kind!r}: need 'friction_id'")
    cfg = scenario.mode.experiment
    kw = {}
    if args.reps is not None:
        kw["repetitions"] = args.reps
    if args.levels is not None:
        kw["levels_n"] = tuple(args.levels)
    if args.axes is not None:
        kw["axes"] = tuple(args.axes)
    if args.methods is not None:
        kw["methods"] = tuple(dict.fromkeys(["none", *args.methods]))
    if args.seed is not None:
        kw["seed"] = args.seed
    # validate through the dataclass (clear errors naming the field)
    cfg = FrictionIdConfig(**{**{f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}, **kw})
    return dataclasses.replace(scenario, mode=dataclasses.replace(scenario.mode, experiment=cfg))


def run(args) -> int:
    """Run the experiment, print Table 3-3 and the compensation figures, write plots and JSON."""
    scenario = _config(args)
    from iras_drake.experiments.friction import run_friction_experiment
    from iras_drake.trainer.friction_id import plot_fit_surface, plot_mean_friction, save_fit_params

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    res = run_friction_experiment(scenario, progress=True)
    cfg = scenario.mode.experiment
    save_fit_params(out / "friction_fit.json", res.fits, {"scenario": scenario.name, "seed": cfg.seed})
    files = []
    if not args.no_plots:
        for ax in cfg.axes:
            p = out / f"fig_3_11_{ax}.png"
            plot_mean_friction(res.surfaces["none"][ax], p, f"Friction on the {ax} axis without compensation")
            files.append(str(p))
            p = out / f"fig_3_12_{ax}.png"
            plot_fit_surface(res.samples["none"][ax], res.fits[ax], p, f"Eq 3.17 fit, {ax} axis",
                             v_max=cfg.v_max_mps, seed=cfg.seed)
            files.append(str(p))
            for method in cfg.methods:
                if method == "none":
                    continue
                p = out / f"fig_3_13_{ax}_{method}.png"
                plot_mean_friction(res.surfaces[method][ax], p,
                                   f"Residual friction on the {ax} axis, {method} compensation")
                files.append(str(p))
    doc = {"axes": res.metrics, "levels_n": list(cfg.levels_n), "repetitions": cfg.repetitions,
           "methods": list(cfg.methods), "files": files,
           "fit_file": str(out / "friction_fit.json"),
           "surfaces": {m: {ax: s.to_json() for ax, s in d.items()} for m, d in res.surfaces.items()}}
    (out / "friction_id.json").write_text(json.dumps(doc, indent=1))
    if args.json:
        summary = {k: v for k, v in doc.items() if k != "surfaces"}
        print(json.dumps(summary))
        return 0
    print("Eq 3.17 fit (Table 3-3): friction N at the contact; v m/s; f_des N")
    print(f"{'axis':6s} {'mu_e':>8s} {'a2 1/N':>8s} {'a1':>8s} {'a0 N':>8s} {'v_s m/s':>8s} "
          f"{'R^2 %':>7s} {'adjR^2 %':>8s} {'RMSE N':>7s} {'vs truth N':>10s}")
    for ax, m in res.metrics.items():
        p = m["fit"]["params"]
        print(f"{ax:6s} {p['mu_e']:8.4f} {p['a2']:8.4f} {p['a1']:8.4f} {p['a0']:8.4f} {p['v_s']:8.4f} "
              f"{100 * m['fit']['r2']:7.2f} {100 * m['fit']['adj_r2']:8.2f} {m['fit']['rmse']:7.3f} "
              f"{m['fit_rms_error_vs_truth_N']:10.3f}")
    print("Compensation (3.4.2): volume reduction under the mean friction surface, max mean residual")
    for ax, m in res.metrics.items():
        for method in cfg.methods:
            if method == "none":
                print(f"{ax:6s} {'none':13s} volume {m['none']['volume_n2_m_per_s']:.4f} N^2*m/s, "
                      f"max {m['none']['max_residual_N']:.3f} N")
            else:
                print(f"{ax:6s} {method:13s} reduction {m[method]['volume_reduction_pct']:6.2f} %, "
                      f"max residual {m[method]['max_residual_N']:.3f} N")
    print(f"wrote {len(files)} figures and JSON to {out}/")
    return 0
