"""Tool-tissue contact force (pure): a stiffness k_hap (eq 3.11) plus damping, saturated.

Each tool tip is a sphere of the tool's ``tip_radius_m`` at the kinematic tip (eq 3.1). Against
an organ whose surface lies at signed distance ``d`` from the tip centre (normal ``n``), the
penetration is ``delta = r_tip - d`` and the tissue pushes back along ``n`` with
``f_n = k_hap delta - c (v . n)`` (never pulling: ``f_n >= 0``). The sum over organs plus the
retraction of held tissue is capped at ``force_limit_n`` in magnitude, so a tool pushed deep never
gets an unbounded force (the cap is the documented limit of :class:`PatientConfig`).
"""

from __future__ import annotations

import math

import numpy as np


def contact_force(d: float, n: np.ndarray, v_tip: np.ndarray, tip_radius_m: float,
                  k_hap: float, damping: float) -> np.ndarray:
    """Force on the tip from one organ (N, world frame) -- the environment stiffness k_hap of eq 3.11.

    ``d`` signed distance tip centre -> surface (m), ``n`` outward normal, ``v_tip`` tip velocity
    (m/s), ``k_hap`` N/m, ``damping`` N*s/m. Zero out of contact (``d >= tip_radius_m``).
    """
    delta = tip_radius_m - d
    if delta <= 0.0:
        return np.zeros(3)
    fn = k_hap * delta - damping * float(np.dot(v_tip, n))
    return max(fn, 0.0) * np.asarray(n, float)


def hold_force(tip: np.ndarray, anchor: np.ndarray, v_tip: np.ndarray, k_hold: float,
               damping: float) -> np.ndarray:
    """Retraction force of grasped tissue (N): a spring from the tip back to where it took hold."""
    return -k_hold * (np.asarray(tip) - anchor) - damping * np.asarray(v_tip)


def saturate(f: np.ndarray, limit: float) -> np.ndarray:
    """``f`` scaled down to magnitude ``limit`` (N) if it is larger; direction kept."""
    m = math.sqrt(float(f @ f))
    return f * (limit / m) if m > limit else f


def contact_pressure(force_n: float, tip_radius_m: float) -> float:
    """Contact pressure (Pa): normal force over the tip's cross-section pi r^2."""
    return force_n / (np.pi * tip_radius_m**2)
