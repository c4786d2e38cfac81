"""What the patient model computes, laid out for the laparoscope's image (pure numpy, no Drake).

The render engine's geometry is fixed once registered, so the changing scene is a fixed pool of
parts on their own frames, posed every frame and parked far outside the view when unused:

- the gallbladder group, moved by the grasp's displacement (the retraction);
- the cystic duct as :data:`DUCT_PIECES` overlapping capsules from its gallbladder end to its
  common-duct end, spread along the duct as the patient model stretches it
  (:meth:`~iras_drake.patient.interaction.PatientModel.duct_now`) and, once divided at
  ``divided_at``, split into the two parts with a gap :data:`CUT_GAP_M` between them;
- the clips across the duct at their position ``s`` along it (0 gallbladder end .. 1 common end);
- the marks where events happened: bleeding sites, cautery (char) marks, perfusion (blanching).

:func:`display_vector` packs one :class:`~iras_drake.patient.interaction.InteractionState` into a
fixed-length float vector (:data:`DISPLAY_SIZE`; NaN = absent), which is all a render process
needs each frame beside the joint positions; :meth:`SceneDisplay.poses` turns it into the pool's
poses (4 x 4, world). See docs/architecture.md, "The laparoscope view".
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: Pool sizes: duct pieces, clips, and marks of each kind (the newest are kept).
DUCT_PIECES = 24
MAX_CLIPS = 8
MARK_KINDS = ("bleeding", "cautery", "perfusion")
MAX_MARKS = {"bleeding": 12, "cautery": 32, "perfusion": 8}
#: The event kinds drawn as each mark (cautery inside and outside the dissection zone both burn).
MARK_EVENTS = {"bleeding": ("bleeding",), "cautery": ("cautery", "cautery_outside"),
               "perfusion": ("perfusion",)}
#: Gap between the two parts of a divided duct (m).
CUT_GAP_M = 0.004
#: Where unused parts are parked (world, m): far beyond any clipping range (<= 2 m).
PARKED = np.array([0.0, 0.0, 50.0])

_OFF_DISP, _OFF_CUT, _OFF_CLIPS = 0, 3, 4
_OFF_MARKS = {}
_o = _OFF_CLIPS + MAX_CLIPS
for _k in MARK_KINDS:
    _OFF_MARKS[_k] = _o
    _o += 3 * MAX_MARKS[_k]
#: Length of :func:`display_vector`'s output.
DISPLAY_SIZE = _o
del _o, _k


def empty_display() -> np.ndarray:
    """The display vector of an untouched patient (no displacement, nothing placed)."""
    v = np.full(DISPLAY_SIZE, np.nan)
    v[_OFF_DISP:_OFF_DISP + 3] = 0.0
    return v


def display_vector(state) -> np.ndarray:
    """Pack ``state`` (an ``InteractionState``) for :meth:`SceneDisplay.poses`: the gallbladder's
    displacement (3, m), where the duct was divided (1, NaN: intact), the clips' ``s`` (NaN:
    none) and the newest marks' positions of each kind (3 each, m; NaN: none)."""
    v = empty_display()
    v[_OFF_DISP:_OFF_DISP + 3] = np.asarray(state.displacement, float)
    if state.divided_at is not None:
        v[_OFF_CUT] = float(state.divided_at)
    clips = [c.s for c in state.clips][-MAX_CLIPS:]
    v[_OFF_CLIPS:_OFF_CLIPS + len(clips)] = clips
    for kind in MARK_KINDS:
        events = MARK_EVENTS[kind]
        pos = [e.position for e in state.events if e.kind in events][-MAX_MARKS[kind]:]
        if pos:
            o = _OFF_MARKS[kind]
            v[o:o + 3 * len(pos)] = np.asarray(pos, float).ravel()
    return v


def _z_to(direction: np.ndarray) -> np.ndarray:
    """A rotation (3 x 3) whose third column is the unit ``direction``."""
    z = direction / max(float(np.linalg.norm(direction)), 1e-12)
    helper = np.array([0.0, 0.0, 1.0]) if abs(z[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    x = np.cross(helper, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def _pose(rotation: np.ndarray | None, position) -> np.ndarray:
    x = np.eye(4)
    if rotation is not None:
        x[:3, :3] = rotation
    x[:3, 3] = position
    return x


@dataclass
class SceneDisplay:
    """The pool of changing parts for one patient: ``duct_now(displacement) -> Capsule`` (the
    patient model's stretched duct), its rest radius and taper, and the longest duct drawn
    (``max_length_m``: rest length plus the grasp's slip distance), which sets the pieces'
    length so that they overlap up to it."""

    duct_now: object
    radius_m: float
    rest_length_m: float
    max_length_m: float
    taper: float = 0.8

    @classmethod
    def for_scene(cls, scene, config=None) -> SceneDisplay:
        """The display of ``scene`` under ``config`` (a ``PatientConfig``; default: the built-in)."""
        from iras_drake.patient.config import PatientConfig
        from iras_drake.patient.interaction import PatientModel

        cfg = config or PatientConfig()
        model = PatientModel(scene, cfg)
        d = model.duct0
        rest = float(np.linalg.norm(d.b - d.a))
        return cls(model.duct_now, float(d.radius), rest, rest + float(cfg.slip_m))

    @property
    def piece_length_m(self) -> float:
        """Cylinder length of each duct piece (m): the pieces cover ``max_length_m`` when spread."""
        return 1.15 * self.max_length_m / DUCT_PIECES

    def piece_radii(self) -> np.ndarray:
        """Radius of each duct piece (m), tapering from the gallbladder end like the duct's mesh."""
        s = (np.arange(DUCT_PIECES) + 0.5) / DUCT_PIECES
        return self.radius_m * (1.0 + (self.taper - 1.0) * s)

    def names(self) -> list[tuple[str, str]]:
        """(kind, name) of every part in the pool, in the order of :meth:`poses`: ``gallbladder``,
        then ``duct``, ``clip`` and each mark kind."""
        out = [("gallbladder", "gallbladder_group")]
        out += [("duct", f"duct_{k}") for k in range(DUCT_PIECES)]
        out += [("clip", f"clip_{k}") for k in range(MAX_CLIPS)]
        for kind in MARK_KINDS:
            out += [(kind, f"{kind}_{k}") for k in range(MAX_MARKS[kind])]
        return out

    def poses(self, vector: np.ndarray) -> np.ndarray:
        """World poses (N, 4, 4) of :meth:`names` for a :func:`display_vector`."""
        v = np.asarray(vector, float)
        disp = np.nan_to_num(v[_OFF_DISP:_OFF_DISP + 3])
        out = np.tile(_pose(None, PARKED), (len(self.names()), 1, 1))
        out[0] = _pose(None, disp)
        duct = self.duct_now(disp)
        a, b = np.asarray(duct.a, float), np.asarray(duct.b, float)
        ab = b - a
        rot = _z_to(ab)
        cut = v[_OFF_CUT]
        if math.isnan(cut):
            parts = [(a, b, 0, DUCT_PIECES)]
        else:
            u = ab / max(float(np.linalg.norm(ab)), 1e-12)
            c = a + float(cut) * ab
            n0 = int(np.clip(round(DUCT_PIECES * float(cut)), 1, DUCT_PIECES - 1))
            parts = [(a, c - 0.5 * CUT_GAP_M * u, 0, n0), (c + 0.5 * CUT_GAP_M * u, b, n0, DUCT_PIECES)]
        half = 0.5 * self.piece_length_m
        for p0, p1, k0, k1 in parts:
            seg = p1 - p0
            length = float(np.linalg.norm(seg))
            n = k1 - k0
            if length <= 2 * half:  # shorter than one piece: all of its pieces at its middle
                centres = np.tile(0.5 * (p0 + p1), (n, 1))
            else:  # from one piece's half length inside each end, evenly
                u = seg / length
                s = np.linspace(half, length - half, n) if n > 1 else np.array([0.5 * length])
                centres = p0 + s[:, None] * u
            for j, centre in enumerate(centres):
                out[1 + k0 + j] = _pose(rot, centre)
        o = 1 + DUCT_PIECES
        for k in range(MAX_CLIPS):
            s = v[_OFF_CLIPS + k]
            if not math.isnan(s):
                out[o + k] = _pose(rot, a + s * ab)
        o += MAX_CLIPS
        for kind in MARK_KINDS:
            m = MAX_MARKS[kind]
            pos = v[_OFF_MARKS[kind]:_OFF_MARKS[kind] + 3 * m].reshape(m, 3)
            for k in range(m):
                if not np.isnan(pos[k]).any():
                    out[o + k] = _pose(None, pos[k])
            o += m
        return out
