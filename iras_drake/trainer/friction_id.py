"""Friction identification experiment of thesis 3.4.2: protocol, statistics, eq 3.17 fit, plots.

The experiment (3.4.2): the robot outputs a haptic force ``f_des`` of 1-7 N on the pitch or the yaw
axis; the user pushes the handle against it from one end of the arc to the other at velocities of
0-0.125 m/s (at the contact area, Fig 3-10); 50 repetitions per level. The friction is the measured
force minus the desired output. Eq 3.17 is fitted to the samples by nonlinear least squares; the
fit is reported with R^2, adjusted R^2 and RMSE (Table 3-3). The same experiment with compensation
gives the residual friction (Fig 3-13) and the drop of the volume under the mean friction surface.

Everything here is pure numpy/scipy: the protocol (:func:`stroke_speeds`, :func:`intended_motion`),
the binning (:func:`bin_samples`), the fit (:func:`fit_eq317`), the figures of merit
(:func:`surface_volume`, :func:`rms_vs_truth`) and the plots. The samples come either from the Drake
diagram (``iras friction-id``) or from :func:`iras_drake.control.friction_stroke.simulate_axis`, a
vectorised one-axis model of the
same experiment (contact-equivalent mass, eq 3.17 friction, a hand impedance, sensor and encoder
quantisation) used by the tests and as a quick check.

Deviation from the thesis, documented: each repetition is one *steady* stroke at its own target
speed (the speeds spread over 0-0.125 m/s), and the samples of the ramp-up are dropped. The pitch
arc's equivalent mass at 60 mm is about 12 kg: while the handle accelerates, ``m a`` would add
several newtons to "measured - desired" and swamp the 1-3 N friction.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from iras_drake.config import ConfigError
from iras_drake.trainer.friction import StribeckParams, stribeck_force

#: Schema version of the fitted-parameter JSON files.
FIT_SCHEMA_VERSION = 1
#: Order of the eq 3.17 parameters in fits.
PARAM_NAMES = ("mu_e", "a2", "a1", "a0", "v_s")


# --- protocol ---------------------------------------------------------------------------------


def stroke_speeds(n_levels: int, repetitions: int, v_min: float, v_max: float, jitter: float,
                  rng: np.random.Generator) -> np.ndarray:
    """Target contact speed (m/s) of each repetition, shape ``(n_levels, repetitions)``.

    Repetition k of every level aims at ``v_min + (v_max - v_min) (k + 0.5) / repetitions``,
    scaled by ``1 + jitter * U(-1, 1)`` and clipped to ``[v_min, v_max]`` (a user never hits the
    same pace twice); the order within a level is shuffled.
    """
    base = v_min + (v_max - v_min) * (np.arange(repetitions) + 0.5) / repetitions
    out = base[None, :] * (1.0 + jitter * rng.uniform(-1.0, 1.0, size=(n_levels, repetitions)))
    out = np.clip(out, max(v_min, 1e-4), v_max)
    for row in out:
        rng.shuffle(row)
    return out


def intended_motion(t, speed, ramp_s: float):
    """Position (m) and velocity (m/s) of the hand's intended motion along the stroke.

    The velocity rises smoothly (``3 s^2 - 2 s^3`` with ``s = t / ramp_s``) from 0 to ``speed``
    and then stays; the position is its integral. Broadcasts over ``t`` and ``speed``.
    """
    t = np.asarray(t, dtype=float)
    speed = np.asarray(speed, dtype=float)
    s = np.clip(t / ramp_s, 0.0, 1.0)
    vel = speed * (3 * s**2 - 2 * s**3)
    tr = np.minimum(t, ramp_s)
    pos = speed * (tr**3 / ramp_s**2 - tr**4 / (2 * ramp_s**3)) + speed * np.maximum(t - ramp_s, 0.0)
    return pos, vel


@dataclass
class FrictionSamples:
    """Measurements of one (axis, method) run: one entry per kept sample.

    ``v`` contact speed (m/s, along the push), ``f_des`` desired output magnitude (N),
    ``friction`` measured force minus desired (N), ``level`` index into the levels, ``rep`` the
    repetition.
    """

    v: np.ndarray
    f_des: np.ndarray
    friction: np.ndarray
    level: np.ndarray
    rep: np.ndarray

    @staticmethod
    def concat(parts: list[FrictionSamples]) -> FrictionSamples:
        """Join several sample sets."""
        return FrictionSamples(*(np.concatenate([getattr(p, f.name) for p in parts])
                                 for f in dataclasses.fields(FrictionSamples)))

    def to_json(self) -> dict:
        """Plain lists (for saving)."""
        return {f.name: getattr(self, f.name).tolist() for f in dataclasses.fields(self)}


# --- one-axis reference simulation ------------------------------------------------------------


@dataclass
class BinnedSurface:
    """Mean and standard deviation of the friction per (level, velocity bin), N; ``count`` samples."""

    levels: np.ndarray
    v_centers: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    count: np.ndarray

    def to_json(self) -> dict:
        """Plain lists (NaN for empty bins becomes null)."""
        def clean(a):
            return [[None if not np.isfinite(x) else float(x) for x in row] for row in a]
        return {"levels_n": self.levels.tolist(), "v_centers_mps": self.v_centers.tolist(),
                "mean_n": clean(self.mean), "std_n": clean(self.std), "count": self.count.tolist()}


def bin_samples(samples: FrictionSamples, levels, bin_width: float, v_max: float) -> BinnedSurface:
    """Fig 3-11 statistics: samples binned by velocity ``[0, v_max]`` in ``bin_width`` (m/s)."""
    levels = np.asarray(levels, dtype=float)
    n_bins = int(np.ceil(v_max / bin_width - 1e-9))
    edges = np.arange(n_bins + 1) * bin_width
    centers = 0.5 * (edges[1:] + edges[:-1])
    mean = np.full((len(levels), n_bins), np.nan)
    std = np.full((len(levels), n_bins), np.nan)
    count = np.zeros((len(levels), n_bins), dtype=int)
    b = np.floor(samples.v / bin_width).astype(int)
    ok = (samples.v >= 0) & (b < n_bins)
    for i in range(len(levels)):
        for j in range(n_bins):
            sel = ok & (samples.level == i) & (b == j)
            c = int(sel.sum())
            count[i, j] = c
            if c:
                mean[i, j] = samples.friction[sel].mean()
                std[i, j] = samples.friction[sel].std()
    return BinnedSurface(levels, centers, mean, std, count)


def surface_volume(surface: BinnedSurface, mask: np.ndarray | None = None) -> float:
    """Volume under the |mean friction| surface, N * (m/s) * N = N^2*m/s (bins x levels, midpoint rule).

    ``mask`` restricts to the bins filled in every compared surface (default: this one's).
    """
    mask = np.isfinite(surface.mean) if mask is None else mask
    dv = surface.v_centers[1] - surface.v_centers[0] if len(surface.v_centers) > 1 else 1.0
    df = np.diff(surface.levels).mean() if len(surface.levels) > 1 else 1.0
    return float(np.nansum(np.where(mask, np.abs(surface.mean), 0.0)) * dv * df)


def volume_reduction_pct(base: BinnedSurface, other: BinnedSurface) -> float:
    """Drop of the volume under the mean friction surface, % (3.4.2), on the bins both filled."""
    mask = np.isfinite(base.mean) & np.isfinite(other.mean)
    v0 = surface_volume(base, mask)
    return float(100.0 * (1.0 - surface_volume(other, mask) / v0)) if v0 > 0 else float("nan")


def max_residual(surface: BinnedSurface) -> float:
    """Largest |mean friction| over the filled bins, N."""
    return float(np.nanmax(np.abs(surface.mean)))


# --- fit of eq 3.17 ---------------------------------------------------------------------------


@dataclass
class FitResult:
    """Eq 3.17 fit: parameters, R^2, adjusted R^2, RMSE (N, on n - p degrees of freedom), n samples."""

    params: StribeckParams
    r2: float
    adj_r2: float
    rmse: float
    n: int
    n_params: int = 5
    extra: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        """Table 3-3 row plus the parameters."""
        p = {k: float(getattr(self.params, k)) for k in PARAM_NAMES}
        return {"params": p, "r2": self.r2, "adj_r2": self.adj_r2, "rmse": self.rmse, "n": self.n}


def eq317(theta, v, f_des) -> np.ndarray:
    """Eq 3.17 with ``theta = (mu_e, a2, a1, a0, v_s)`` at speeds ``v`` (m/s) and outputs ``f_des`` (N)."""
    mu_e, a2, a1, a0, v_s = theta
    return stribeck_force(v, f_des, mu_e, a2, a1, a0, v_s)


def fit_eq317(samples: FrictionSamples, fit_v_s: bool = True, v_s0: float = 0.02,
              radius_m: float = 0.06, v_min: float = 0.0) -> FitResult:
    """Nonlinear least squares fit of eq 3.17 to the samples (scipy ``least_squares``, trust region).

    Only samples with ``v > v_min`` enter (m/s; above the plant's sign band, where eq 3.17 with a
    true ``sgn`` holds: the first millimetres per second are the handle breaking away). With
    ``fit_v_s`` False the Stribeck velocity stays ``v_s0`` (the thesis reports four parameters).
    R^2 = 1 - SS_res/SS_tot; adjusted R^2 with n - p - 1 degrees of freedom;
    RMSE = sqrt(SS_res / (n - p)) (the Matlab curve fitting toolbox's).
    """
    from scipy.optimize import least_squares

    sel = samples.v > max(v_min, 0.0)
    v, f, y = samples.v[sel], samples.f_des[sel], samples.friction[sel]
    if v.size < 10:
        raise ConfigError(f"friction samples = {v.size}: need at least 10 with v > {v_min} m/s "
                          "to fit eq 3.17")

    def model(th):
        full = th if fit_v_s else np.append(th, v_s0)
        return eq317(full, v, f)

    x0 = [0.1, 0.0, 0.3, 1.5] + ([v_s0] if fit_v_s else [])
    lo = [0.0, -np.inf, -np.inf, -np.inf] + ([1e-4] if fit_v_s else [])
    hi = [np.inf, np.inf, np.inf, np.inf] + ([0.5] if fit_v_s else [])
    res = least_squares(lambda th: model(th) - y, x0, bounds=(lo, hi), method="trf", x_scale="jac")
    th = res.x if fit_v_s else np.append(res.x, v_s0)
    resid = model(res.x) - y
    n, p = y.size, len(res.x)
    ss_res = float(resid @ resid)
    ss_tot = float(((y - y.mean()) ** 2).sum())
    r2 = 1.0 - ss_res / ss_tot if ss_tot > 0 else float("nan")
    adj = 1.0 - (1.0 - r2) * (n - 1) / (n - p - 1)
    rmse = float(np.sqrt(ss_res / (n - p)))
    params = StribeckParams(*(float(x) for x in th), radius_m=radius_m)
    return FitResult(params, float(r2), float(adj), rmse, int(n), p, {"cost": float(res.cost)})


def rms_vs_truth(fit: StribeckParams, truth: StribeckParams, levels, v_centers) -> float:
    """RMS difference (N) of the fitted and the true eq 3.17 over the experiment grid (levels x bins)."""
    ff, vv = np.meshgrid(np.asarray(levels, float), np.asarray(v_centers, float), indexing="ij")
    a = eq317(fit.as_array(), vv, ff)
    b = eq317(truth.as_array(), vv, ff)
    return float(np.sqrt(np.mean((a - b) ** 2)))


def save_fit_params(path: str | Path, fits: dict[str, FitResult], meta: dict | None = None) -> None:
    """Write the fits as JSON (schema :data:`FIT_SCHEMA_VERSION`), readable by :func:`load_fit_params`."""
    axes = {}
    for axis, fr in fits.items():
        d = {k: float(getattr(fr.params, k)) for k in PARAM_NAMES}
        d["radius_m"] = float(fr.params.radius_m)
        d.update(r2=fr.r2, adj_r2=fr.adj_r2, rmse=fr.rmse, n=fr.n)
        axes[axis] = d
    doc = {"schema_version": FIT_SCHEMA_VERSION, "model": "eq 3.17", "units": {
        "mu_e": "-", "a2": "1/N", "a1": "-", "a0": "N", "v_s": "m/s", "radius_m": "m"},
        "axes": axes, "meta": meta or {}}
    Path(path).write_text(json.dumps(doc, indent=2))


def load_fit_params(path: str | Path) -> dict[str, StribeckParams]:
    """Read the eq 3.17 fits written by friction-id (``{"schema_version", "axes": {"pitch": ...}}``)."""
    from iras_drake.checks import guard, read_json

    data = read_json(path, ConfigError)
    if not isinstance(data, dict) or data.get("schema_version") != FIT_SCHEMA_VERSION:
        raise ConfigError(f"expected {FIT_SCHEMA_VERSION}", file=path, field="schema_version",
                          value=data.get("schema_version") if isinstance(data, dict) else data)
    out = {}
    with guard(ConfigError, path, "friction fit"):
        for axis, p in data.get("axes", {}).items():
            if axis not in ("pitch", "yaw", "roll", "translation", "grasp"):
                raise ConfigError("unknown axis", file=path, field="axes", value=axis)
            keys = ("mu_e", "a2", "a1", "a0", "v_s", "radius_m")
            out[axis] = StribeckParams(**{k: float(p[k]) for k in keys if k in p})
    return out


# --- plots ------------------------------------------------------------------------------------


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_mean_friction(surface: BinnedSurface, path: str | Path, title: str) -> None:
    """Fig 3-11 / 3-13: mean friction (N) vs contact velocity (m/s) per output level, std bars."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for i, lvl in enumerate(surface.levels):
        ok = np.isfinite(surface.mean[i])
        ax.errorbar(surface.v_centers[ok], surface.mean[i, ok], yerr=surface.std[i, ok], capsize=2,
                    marker="o", ms=3, lw=1, elinewidth=0.8, ecolor="tab:red", label=f"{lvl:g} N")
    ax.set_xlabel("velocity at the contact (m/s)")
    ax.set_ylabel("friction force (N)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(title="haptic output", fontsize=8, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_fit_surface(samples: FrictionSamples, fit: FitResult, path: str | Path, title: str,
                     v_max: float = 0.125, max_points: int = 1500, seed: int = 0) -> None:
    """Fig 3-12: fitted eq 3.17 surface (mesh) over down-sampled measurements (dots), N."""
    plt = _plt()
    rng = np.random.default_rng(seed)
    idx = rng.permutation(samples.v.size)[:max_points]
    fig = plt.figure(figsize=(7, 5))
    ax = fig.add_subplot(projection="3d")
    ax.scatter(samples.v[idx], samples.f_des[idx], samples.friction[idx], s=2, c="k")
    vv, ff = np.meshgrid(np.linspace(1e-4, v_max, 40),
                         np.linspace(samples.f_des.min(), samples.f_des.max(), 15))
    ax.plot_wireframe(vv, ff, eq317(fit.params.as_array(), vv, ff), rstride=1, cstride=2, lw=0.5,
                      color="tab:blue")
    p = fit.params
    ax.set_title(f"{title}\nmu_e={p.mu_e:.3f} a2={p.a2:.3f} 1/N a1={p.a1:.3f} a0={p.a0:.3f} N "
                 f"v_s={p.v_s:.4f} m/s, R^2={fit.r2:.4f}", fontsize=8)
    ax.set_xlabel("velocity (m/s)")
    ax.set_ylabel("haptic output (N)")
    ax.set_zlabel("friction (N)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


__all__ = [
    "FIT_SCHEMA_VERSION", "PARAM_NAMES", "stroke_speeds", "intended_motion", "FrictionSamples",
    "BinnedSurface", "bin_samples", "surface_volume",
    "volume_reduction_pct", "max_residual", "FitResult", "eq317", "fit_eq317", "rms_vs_truth",
    "save_fit_params", "load_fit_params", "plot_mean_friction", "plot_fit_surface",
]
