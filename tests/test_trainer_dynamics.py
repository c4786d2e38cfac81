"""Mass matrix and gravity of the URDF plant against eq 3.5 and 3.7 (with the errata noted).

Eq 3.5 treats the instrument as one body at the tip. With several bodies on the shaft axis, the
same derivation gives, with ``Ix = sum(Ix_b + m_b d_b^2)`` over the bodies that pitch
(``d_b`` the signed distance of body b's centre of mass from the trocar along the shaft) and
``Iz`` the shaft-axis inertia of the bodies that roll:

- D22 = Ix c1^2 + Iz s1^2 (+ the pitch link's Iz s1^2 and the yaw arc's Iyy), D23 = -Iz s1,
  D33 = Iz, D44 = m: as printed in eq 3.5 (there ``m q4^2`` is the point-mass case of
  ``sum m_b d_b^2``).
- D11 = Ix, D12 = D13 = 0. The printed D11 = Ix c2^2 + Iz s2^2 + m q4^2 c2^2, D12 = -Iz s1 s2,
  D13 = Iz s2 belong to a mechanism whose base axis is pitch (R = Rx(q1) Ry(q2)); eq 3.1 puts yaw
  at the base (R = Ry(q2) Rx(q1) Rz(q3)), and the URDF follows eq 3.1.
- Eq 3.7: g1 = -m l g s1 c2, g2 = -m l g c1 s2, g3 = 0 hold for the gravity generalized force
  with ``m l = sum m_b d_b``; g4 prints an extra l -- the force along the shaft is m g c1 c2.
"""

from __future__ import annotations

import numpy as np

G = 9.81
# URDF numbers, documented in models/urdf/generate_urdf.py
PITCH_LINK = dict(m=0.15, d=0.0, ix=5e-4, iz=5e-4)
ROLL_LINK = dict(m=0.05, d=0.0, ix=2e-5, iz=2e-5)
INSTRUMENT_COM = 0.3613
JAW_COM = 0.006
YAW_IYY = 1.5e-3


def bodies(q4):
    return [
        PITCH_LINK,
        ROLL_LINK,
        dict(m=0.30, d=q4 - INSTRUMENT_COM, ix=4.2e-3, iz=2.0e-4),
        dict(m=0.02, d=q4 + JAW_COM, ix=2e-5, iz=2e-5),
    ]


def eq35_generalised(q):
    """Eq 3.5 generalised to the URDF's bodies (see the module docstring)."""
    q1, q4 = q[0], q[3]
    s1, c1 = np.sin(q1), np.cos(q1)
    bs = bodies(q4)
    ix = sum(b["ix"] + b["m"] * b["d"] ** 2 for b in bs)
    iz_roll = sum(b["iz"] for b in bs[1:])
    d = np.zeros((4, 4))
    d[0, 0] = ix
    d[1, 1] = ix * c1**2 + (iz_roll + PITCH_LINK["iz"]) * s1**2 + YAW_IYY
    d[1, 2] = d[2, 1] = -iz_roll * s1
    d[2, 2] = iz_roll
    d[3, 3] = 0.30 + 0.02
    return d


def test_mass_matrix_matches_eq35(model):
    plant, ctx, perm = model
    rng = np.random.default_rng(5)
    for _ in range(20):
        q = np.zeros(10)
        q[:4] = rng.uniform([-1.0, -1.0, -3.0, 0.0], [1.0, 1.0, 3.0, 0.35])
        plant.SetPositions(ctx, perm.T @ q)
        m = perm @ plant.CalcMassMatrix(ctx) @ perm.T
        np.testing.assert_allclose(m[:4, :4], eq35_generalised(q), atol=1e-12)
        # the arms are decoupled
        np.testing.assert_allclose(m[:5, 5:], 0.0, atol=1e-15)


def test_gravity_matches_eq37(model):
    plant, ctx, perm = model
    rng = np.random.default_rng(6)
    for _ in range(20):
        q = np.zeros(10)
        q[:4] = rng.uniform([-1.0, -1.0, -3.0, 0.0], [1.0, 1.0, 3.0, 0.35])
        plant.SetPositions(ctx, perm.T @ q)
        tau_g = perm @ plant.CalcGravityGeneralizedForces(ctx)
        s1, c1, s2, c2 = np.sin(q[0]), np.cos(q[0]), np.sin(q[1]), np.cos(q[1])
        ml = sum(b["m"] * b["d"] for b in bodies(q[3]))
        m_shaft = 0.30 + 0.02
        expected = [-ml * G * s1 * c2, -ml * G * c1 * s2, 0.0, m_shaft * G * c1 * c2]
        np.testing.assert_allclose(tau_g[:4], expected, atol=1e-12)
