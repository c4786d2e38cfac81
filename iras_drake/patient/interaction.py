"""The virtual patient's interaction model (pure): contact forces, grasping, and surgical events.

:class:`PatientModel` advances an immutable :class:`InteractionState` one sample at a time from
the trainer's joint state (q, v: 10 + 10, project order), the footswitch and the tool per arm.
Each sample it computes the tissue force on both tool tips (:mod:`iras_drake.patient.contact`),
maps it to joint space by ``tau = J^T f`` (``J`` the tip's linear Jacobian of eq 3.2 in the world
frame) and appends the events whose condition became true:

==================  ==========================================================================
event ``kind``      fires when
==================  ==========================================================================
``tool_change``     the tool of a port changes (``info``: ``from``, ``to``)
``grasp``           a grasp tool's handle, closing from open, is below ``grasp_close_rad``
                    and still closing with its tip sphere at least ``grasp_bite_m`` into
                    graspable tissue (``info.tissue``)
``release``         a held grasp opens beyond ``release_open_rad``, is pulled beyond ``slip_m``
                    (``info.reason`` ``open``/``slip``/``tool_change``)
``cautery``         the footswitch is pressed with the hook inside the dissection zone (only
                    these count as dissection; ``info.zone_time_s`` accumulates)
``cautery_outside`` the footswitch is pressed with the hook outside the dissection zone
``clip``            the clip applicator, opened past ``clip_open_rad``, is squeezed shut with
                    the duct within ``duct_capture_m`` of its jaws (a segment of the tool's jaw
                    length from the tip back along the shaft) (``info``: ``s`` along the duct from the
                    gallbladder end, 0..1; the nearest clip-site landmark ``site`` and its
                    distance ``site_distance_m``)
``clip_missed``     the same away from the duct (the clip falls)
``cut``             the scissors, opened past ``cut_open_rad``, close with the duct within
                    ``duct_capture_m`` of the blades (``info``:
                    ``s``, ``between_clips``, ``clips_gallbladder_side``, ``clips_common_side``,
                    ``cut_site_distance_m``); the first cut divides the duct
``bleeding``        a tip deeper than ``collision_depth_m`` (scissors, hook; blunt tools
                    ``blunt_collision_depth_m``, none while holding tissue; the energised hook
                    at any depth) in a vascular structure (``info.trigger`` ``collision``),
                    or a grasp tool's handle opened beyond ``handle_open_threshold_rad`` with
                    the jaws in tissue (``handle_opening``)
``perfusion``       the contact pressure exceeds ``pressure_threshold_pa`` (``pressure``)
==================  ==========================================================================

Every condition fires on its rising edge only (one event per occurrence, not per sample) and
re-arms after a hysteresis (see :class:`~iras_drake.patient.config.PatientConfig`). The landmarks
give the anatomy as exposed for the procedure; clip and cut sites are named by the nearest one.
Pulling a held gallbladder displaces the gallbladder group with the tip and stretches the cystic
duct along its axis, whose common-duct end stays fixed (``duct_strain``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from iras_drake.control.force_control import jt_tip_wrench
from iras_drake.conventions import ARMS, N_ARM_JOINTS, N_JOINTS
from iras_drake.data.trial import TOOLS, Event
from iras_drake.fastcheck import all_finite, some
from iras_drake.jit import kernel
from iras_drake.patient.config import PatientConfig
from iras_drake.patient.contact import contact_force, contact_pressure, hold_force, saturate
from iras_drake.patient.geometry import Capsule, segment_segment
from iras_drake.patient.scene import DUCT, Scene
from iras_drake.patient.tools import LIBRARY, Tool, tool_by_id, tool_by_name
from iras_drake.trainer.kinematics import TROCARS_WORLD

#: Every event kind the patient emits, in a fixed order (the ``event_counts`` output).
EVENT_KINDS = ("tool_change", "grasp", "release", "cautery", "cautery_outside", "clip", "clip_missed",
               "cut", "bleeding", "perfusion")
#: The group of organs the cystic duct's gallbladder end is attached to.
DUCT_ATTACHED_GROUP = "gallbladder"
CLIP_SITES = ("clip_site_1", "clip_site_2", "clip_site_3")


def _norm3(v: np.ndarray) -> float:
    return math.sqrt(float(v @ v))


@dataclass(frozen=True)
class Hold:
    """A grasp: which organ, and the tissue point (world, m) where the jaws took hold."""

    organ: str
    anchor: np.ndarray


@dataclass(frozen=True)
class Clip:
    """A deployed clip: position along the duct (0 gallbladder end .. 1 common-duct end), arm, time."""

    s: float
    arm: str
    time: float


@dataclass(frozen=True)
class InteractionState:
    """Everything the patient remembers between samples (replace, never mutate)."""

    time: float = -1.0
    tools: tuple[int, int] = (0, 1)
    handle: tuple[float, float] = (0.0, 0.0)
    armed: tuple[bool, bool] = (False, False)
    holds: tuple[Hold | None, Hold | None] = (None, None)
    clips: tuple[Clip, ...] = ()
    divided_at: float | None = None
    active: frozenset = frozenset()
    events: tuple[Event, ...] = ()
    zone_time_s: float = 0.0
    tissue_force: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS))
    tissue_wrench: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    tips: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    q: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS))
    displacement: np.ndarray = field(default_factory=lambda: np.zeros(3))
    duct_strain: float = 0.0
    smoke: bool = False
    smoke_at: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __deepcopy__(self, memo) -> InteractionState:
        return self  # immutable by contract (every update builds a new one): sharing is safe

    def __copy__(self) -> InteractionState:
        return self


@dataclass
class _Contact:
    organ: str
    d: float
    n: np.ndarray
    delta: float


class PatientModel:
    """Contact forces and events of one scene under one :class:`PatientConfig`."""

    def __init__(self, scene: Scene, config: PatientConfig | None = None):
        self.scene = scene
        self.config = config or PatientConfig()
        self.left_tool = tool_by_name(self.config.left_tool)
        lm = scene.landmarks
        self.zone_centre = lm.point("dissection_zone")
        self.zone_radius = float(lm.radii.get("dissection_zone", 0.012))
        duct = scene.duct()
        self.duct0 = duct
        self._duct_len = _norm3(duct.a - duct.b)
        self._duct_dir = (duct.a - duct.b) / self._duct_len  # from the common duct to the gallbladder
        # Named sites (world, m): the landmarks give the anatomy as exposed for the procedure.
        self._clip_sites = {n: lm.point(n) for n in CLIP_SITES if n in lm.points} or {"duct": duct.a}
        self._cut_site = lm.points.get("cut_site")
        self._groups = {name: o.group for name, o in scene.organs.items()}
        self._names = list(scene.organs)
        self._shapes = {n: o.shape for n, o in scene.organs.items()}
        bounds = [scene.organs[n].shape.bound() for n in self._names]
        self._bound_c = np.array([b[0] for b in bounds], float).reshape(-1, 3)
        self._bound_r = np.array([b[1] for b in bounds], float)
        self._near = np.empty(len(bounds), np.int64)  # scratch of _near_into (not state)
        self._tools = [tool_by_id(i) for i in range(len(TOOLS))]
        self._reach = max(t.tip_radius_m for t in LIBRARY.values()) + 1e-3

    # -- geometry of the current (displaced, stretched) anatomy ---------------------------------

    def duct_now(self, displacement: np.ndarray) -> Capsule:
        """The cystic duct stretched by the gallbladder's ``displacement`` (m).

        The duct's gallbladder end follows the component of the displacement along the duct (the
        pull stretches it; the sideways part is taken up by the pouch and the peritoneum), so the
        duct stays on its line through the landmarks; it shortens to half its length at most.
        """
        d = self.duct0
        if not some(displacement):
            return d
        along = float(displacement @ self._duct_dir)
        along = max(along, -0.5 * self._duct_len)
        return Capsule(d.a + along * self._duct_dir, d.b, d.radius)

    def shape_now(self, name: str, displacement: np.ndarray, moved: bool | None = None):
        """Contact shape of organ ``name`` in the current state (``moved``: displacement != 0)."""
        if name == DUCT:
            return self.duct_now(displacement)
        shape = self._shapes[name]
        if moved is None:
            moved = some(displacement)
        if moved and self._groups[name] == DUCT_ATTACHED_GROUP:
            return shape.moved(displacement)
        return shape

    def _contacts(self, p: np.ndarray, tool: Tool, disp: np.ndarray, skip_group: str | None,
                  skip_organ: str | None) -> list[_Contact]:
        out = []
        slack = _norm3(disp)  # a displaced organ's bound moved at most this far
        moved = slack > 0.0
        # One compiled test against every organ's bounding sphere skips the far ones.
        near = self._near
        for k in near[:_near_into(p, self._bound_c, self._bound_r, slack, self._reach, near)].tolist():
            name = self._names[k]
            if name == skip_organ or (skip_group and self._groups[name] == skip_group):
                continue
            d, n = self.shape_now(name, disp, moved).signed_distance(p)
            out.append(_Contact(name, d, n, tool.tip_radius_m - d))
        return out

    def _displacement(self, tips: np.ndarray, holds) -> np.ndarray:
        """Displacement of the gallbladder group (m): its holder's pull (the mean if both hold it)."""
        pulls = [tips[i] - h.anchor for i, h in enumerate(holds)
                 if h is not None and self._groups.get(h.organ) == DUCT_ATTACHED_GROUP]
        if not pulls:
            return np.zeros(3)
        return pulls[0] if len(pulls) == 1 else 0.5 * (pulls[0] + pulls[1])

    def _union_by_group(self, contacts: list[_Contact]) -> list[_Contact]:
        """Organs of one group form one body (their union): keep only its deepest contact."""
        best: dict[str, _Contact] = {}
        out = []
        for c in contacts:
            g = self._groups[c.organ]
            if not g:
                out.append(c)
            elif g not in best or c.d < best[g].d:
                best[g] = c
        return out + list(best.values())

    def initial_state(self, tools: tuple[int, int] | None = None) -> InteractionState:
        """The state before the first sample (default tools: left grasper, right hook)."""
        tools = tools or (self.left_tool.index, LIBRARY["hook_electrode"].index)
        return InteractionState(tools=tuple(int(t) for t in tools))

    # -- one sample ---------------------------------------------------------------------------

    def update(self, s: InteractionState, t: float, x: np.ndarray, footswitch: bool,
               tools: tuple[int, int]) -> InteractionState:
        """The state after the sample at time ``t`` (s) with joint state ``x`` (20) and inputs."""
        q, v, tools = _checked_inputs(x, tools)
        tool_objs = [self._tools[i] if 0 <= i < len(self._tools) else tool_by_id(i) for i in tools]
        tips, vtips = _tips_world(q, v, TROCARS_WORLD)
        acc = _Sample(s, t)
        self._tool_changes(acc, tips, tools)
        disp = self._displacement(tips, acc.holds)  # by whichever arm holds the gallbladder
        wrench = np.zeros((2, 3))
        for i, arm in enumerate(ARMS):
            tool = tool_objs[i]
            vtip = vtips[i]
            p = tips[i]
            handle = float(q[i * N_ARM_JOINTS + 4])
            hold = acc.holds[i]  # as at the start of this arm's sample (before its release)
            skip_group = self._groups.get(hold.organ) or None if hold else None
            contacts = self._contacts(p, tool, disp, skip_group, hold.organ if hold else None)
            f, f_contact = self._tip_force(p, vtip, tool, contacts, hold)
            wrench[i] = f
            touching = [c for c in contacts if c.delta > 0]
            deepest = max(touching, key=lambda c: c.delta) if touching else None
            if tool.action == "grasp":
                self._grasp_release(acc, i, p, handle, s.handle[i], hold, contacts)
            if tool.action == "cautery":
                self._cautery(acc, arm, p, footswitch, deepest)
            if tool.action in ("clip", "cut"):
                self._clip_cut(acc, i, p, handle, tool, disp)
            self._collision_bleeding(acc, arm, p, tool, footswitch, contacts, hold)
            self._handle_bleeding(acc, arm, p, handle, tool, hold, deepest)
            self._perfusion(acc, arm, p, f_contact, tool, deepest)
        disp = self._displacement(tips, acc.holds)  # after this sample's releases
        tau = np.array(jt_tip_wrench(q, wrench.ravel().tolist()))  # J^T f per arm (eq 3.2)
        return InteractionState(
            time=float(t), tools=tools, handle=(float(q[4]), float(q[9])), armed=tuple(acc.armed),
            holds=tuple(acc.holds), clips=tuple(acc.clips), divided_at=acc.divided_at,
            active=frozenset(acc.active),
            events=s.events + tuple(acc.events) if acc.events else s.events, zone_time_s=acc.zone_time,
            tissue_force=tau, tissue_wrench=wrench, tips=tips, q=q.copy(), displacement=disp,
            duct_strain=self._duct_strain(disp), smoke=acc.smoke, smoke_at=acc.smoke_at,
        )

    def _tool_changes(self, acc: _Sample, tips: np.ndarray, tools: tuple[int, int]) -> None:
        """``tool_change`` per arm whose tool differs from the previous sample's; a held grasp is
        released (``reason`` ``tool_change``) and the arm disarmed."""
        s = acc.prev
        for i, arm in enumerate(ARMS):
            if s.time >= 0 and tools[i] != s.tools[i]:
                acc.emit("tool_change", arm, tips[i], **{"from": TOOLS[s.tools[i]], "to": TOOLS[tools[i]]})
                if acc.holds[i] is not None:
                    acc.emit("release", arm, tips[i], tissue=acc.holds[i].organ, reason="tool_change")
                    acc.holds[i] = None
                acc.armed[i] = False

    def _tip_force(self, p: np.ndarray, vtip: np.ndarray, tool: Tool, contacts: list[_Contact],
                   hold: Hold | None) -> tuple[np.ndarray, np.ndarray]:
        """Tissue force on one tip (N, world) and its contact part for the pressure (N).

        The sum of the contact laws over the organ groups (one body per group), plus the hold's
        spring to its anchor, saturated at ``force_limit_n``. The contact part shares its array
        with the sum when it is not saturated (so it then includes the hold force).
        """
        cfg = self.config
        f = np.zeros(3)
        for c in self._union_by_group(contacts):
            tissue = self.scene.organs[c.organ].tissue
            f += contact_force(c.d, c.n, vtip, tool.tip_radius_m, tissue.stiffness_n_per_m,
                               tissue.damping_ns_per_m)
        f_contact = saturate(f, cfg.force_limit_n)
        if hold is not None:
            tissue = self.scene.organs[hold.organ].tissue
            f += hold_force(p, hold.anchor, vtip, tissue.hold_stiffness_n_per_m, tissue.damping_ns_per_m)
        return saturate(f, cfg.force_limit_n), f_contact

    def _grasp_release(self, acc: _Sample, i: int, p: np.ndarray, handle: float, prev_handle: float,
                       hold: Hold | None, contacts: list[_Contact]) -> None:
        """``grasp`` / ``release`` of a grasp tool on arm ``i`` (handle angles in rad).

        A closing stroke: armed while open; below ``grasp_close_rad`` the jaws take hold as soon
        as they bite ``grasp_bite_m`` into graspable tissue while still closing; a finished stroke
        disarms. A hold is released when opened beyond ``release_open_rad`` or pulled beyond
        ``slip_m`` from its anchor.
        """
        cfg = self.config
        arm = ARMS[i]
        if hold is None:
            if handle >= cfg.grasp_close_rad:
                acc.armed[i] = True
            elif acc.armed[i]:
                near = [c for c in contacts if self.scene.organs[c.organ].tissue.graspable
                        and c.delta >= cfg.grasp_bite_m]
                if handle >= prev_handle:
                    acc.armed[i] = False
                elif near:
                    c = min(near, key=lambda c: c.d)
                    acc.holds[i] = Hold(c.organ, p.copy())
                    acc.armed[i] = False
                    acc.emit("grasp", arm, p, tissue=c.organ)
        else:
            pulled = _norm3(p - hold.anchor)
            if handle > cfg.release_open_rad or pulled > cfg.slip_m:
                reason = "open" if handle > cfg.release_open_rad else "slip"
                acc.emit("release", arm, p, tissue=hold.organ, reason=reason)
                acc.holds[i] = None

    def _cautery(self, acc: _Sample, arm: str, p: np.ndarray, footswitch: bool,
                 deepest: _Contact | None) -> None:
        """``cautery`` (hook inside the dissection zone, latched to 1.2 zone radii) and
        ``cautery_outside`` with the footswitch; the time burnt in the zone (s) and the smoke."""
        in_zone = _norm3(p - self.zone_centre) <= self.zone_radius
        near_zone = _norm3(p - self.zone_centre) <= 1.2 * self.zone_radius
        if acc.rising(f"cautery:{arm}", footswitch and in_zone, footswitch and near_zone):
            acc.emit("cautery", arm, p, zone_time_s=acc.zone_time)
        if acc.rising(f"cautery_outside:{arm}", footswitch and not in_zone):
            acc.emit("cautery_outside", arm, p, tissue=deepest.organ if deepest else "")
        if footswitch and in_zone and f"cautery:{arm}" in acc.prev.active:
            acc.zone_time += acc.dt  # time burnt in the zone since the previous sample
        if footswitch and (in_zone or deepest is not None):
            acc.smoke, acc.smoke_at = True, p.copy()

    def _clip_cut(self, acc: _Sample, i: int, p: np.ndarray, handle: float, tool: Tool,
                  disp: np.ndarray) -> None:
        """``clip`` / ``clip_missed`` / ``cut`` on arm ``i``: armed by opening past
        ``clip_open_rad`` / ``cut_open_rad``, acting on closing below ``grasp_close_rad`` (rad)."""
        cfg = self.config
        arm = ARMS[i]
        open_rad = cfg.clip_open_rad if tool.action == "clip" else cfg.cut_open_rad
        if handle > open_rad:
            acc.armed[i] = True
            return
        if not (acc.armed[i] and handle < cfg.grasp_close_rad):
            return
        acc.armed[i] = False
        on_duct, s_duct, axis_pt = self._jaws_on_duct(i, p, tool, disp)
        if tool.action == "clip":
            if on_duct:
                site = min(self._clip_sites, key=lambda n: _norm3(self._clip_sites[n] - axis_pt))
                dist = _norm3(self._clip_sites[site] - axis_pt)
                acc.clips.append(Clip(s_duct, arm, acc.t))
                acc.emit("clip", arm, axis_pt, s=s_duct, site=site, site_distance_m=dist)
            else:
                acc.emit("clip_missed", arm, p)
        elif on_duct:
            gb = sum(c.s < s_duct for c in acc.clips)
            cd = sum(c.s > s_duct for c in acc.clips)
            cut_d = _norm3(self._cut_site - axis_pt) if self._cut_site is not None else 0.0
            acc.emit("cut", arm, axis_pt, s=s_duct, between_clips=bool(gb and cd),
                     clips_gallbladder_side=int(gb), clips_common_side=int(cd),
                     cut_site_distance_m=cut_d, divides=acc.divided_at is None)
            if acc.divided_at is None:
                acc.divided_at = s_duct

    def _jaws_on_duct(self, i: int, p: np.ndarray, tool: Tool,
                      disp: np.ndarray) -> tuple[bool, float, np.ndarray]:
        """Whether the (stretched) duct is between the jaws of arm ``i``, where along it (0..1
        from the gallbladder end) and its nearest axis point (world, m).

        The jaws: a segment of ``jaw_length_m`` from the tip back along the shaft; the duct is
        between them when it passes within ``duct_capture_m`` of that segment.
        """
        duct = self.duct_now(disp)
        shaft = p - TROCARS_WORLD[i]
        heel = p - tool.jaw_length_m * shaft / max(_norm3(shaft), 1e-9)
        gap, _, s_duct = segment_segment(heel, p, duct.a, duct.b)
        on_duct = gap - duct.radius < self.config.duct_capture_m
        return on_duct, s_duct, duct.a + s_duct * (duct.b - duct.a)

    def _collision_bleeding(self, acc: _Sample, arm: str, p: np.ndarray, tool: Tool, footswitch: bool,
                            contacts: list[_Contact], hold: Hold | None) -> None:
        """``bleeding`` (``collision``): a tip deeper than ``collision_depth_m`` (sharp tools, hook)
        or ``blunt_collision_depth_m`` (blunt, not while holding) in vascular tissue; the
        energised hook at any depth. Latched while in contact."""
        cfg = self.config
        traumatic = tool.sharp or tool.action == "cautery"
        depth = cfg.collision_depth_m if traumatic else cfg.blunt_collision_depth_m
        if tool.action == "cautery" and footswitch:
            depth = 0.0  # an energised hook burns any vascular tissue it touches
        for c in contacts:
            if self.scene.organs[c.organ].tissue.vascular and (traumatic or hold is None):
                if acc.rising(f"collision:{arm}:{c.organ}", c.delta > depth, c.delta > 0):
                    acc.emit("bleeding", arm, p - c.d * c.n, trigger="collision", tissue=c.organ)

    def _handle_bleeding(self, acc: _Sample, arm: str, p: np.ndarray, handle: float, tool: Tool,
                         hold: Hold | None, deepest: _Contact | None) -> None:
        """``bleeding`` (``handle_opening``): a grasp tool's handle opened beyond
        ``handle_open_threshold_rad`` with the jaws in tissue (5 degrees of hysteresis).

        Only jaws that hold or spread tissue tear it: scissors and clip applicator open wide
        around the duct by design.
        """
        cfg = self.config
        in_tissue = deepest is not None or hold is not None
        opened = tool.action == "grasp" and handle > cfg.handle_open_threshold_rad and in_tissue
        hyst = cfg.handle_open_threshold_rad - np.radians(5.0)
        if acc.rising(f"handle:{arm}", opened, tool.action == "grasp" and handle > hyst and in_tissue):
            organ = hold.organ if hold is not None else deepest.organ
            acc.emit("bleeding", arm, p, trigger="handle_opening", tissue=organ)

    def _perfusion(self, acc: _Sample, arm: str, p: np.ndarray, f_contact: np.ndarray, tool: Tool,
                   deepest: _Contact | None) -> None:
        """``perfusion``: the contact pressure (Pa, force over the tip's cross-section) beyond
        ``pressure_threshold_pa`` while touching; re-armed below half of it."""
        cfg = self.config
        pressure = contact_pressure(_norm3(f_contact), tool.tip_radius_m)
        if acc.rising(f"pressure:{arm}", pressure > cfg.pressure_threshold_pa and deepest is not None,
                      pressure > 0.5 * cfg.pressure_threshold_pa):
            acc.emit("perfusion", arm, p - deepest.d * deepest.n, trigger="pressure",
                     tissue=deepest.organ, pressure_pa=pressure)

    def _duct_strain(self, disp: np.ndarray) -> float:
        """Axial strain (1) of the cystic duct stretched by the gallbladder's ``disp`` (m)."""
        duct = self.duct_now(disp)
        length0 = _norm3(self.duct0.b - self.duct0.a)
        return _norm3(duct.b - duct.a) / length0 - 1.0


@kernel
def _near_into(p, centres, radii, slack, reach, out) -> int:
    """The organs whose bounding sphere (``centres`` (K, 3), ``radii`` (K,), m) grown by
    ``slack`` lies within ``reach`` of the tip ``p``: their indices into ``out``, in order; returns
    how many. The distance summed as numpy's ``((c - p) ** 2).sum(axis=1)`` sums it, bit for bit."""
    n = 0
    for k in range(centres.shape[0]):
        d0, d1, d2 = centres[k, 0] - p[0], centres[k, 1] - p[1], centres[k, 2] - p[2]
        if math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) - radii[k] - slack <= reach:
            out[n] = k
            n += 1
    return n


def _tips_world(q: np.ndarray, v: np.ndarray, trocars: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
    """Tip positions (2, 3; m, world) and velocities (per arm (3,), m/s) from ``q``, ``v`` (10).

    Eq 3.1: ``E = q4 (c1 s2, -s1, c1 c2)`` in the trocar frame, ``R_WT = diag(1, -1, -1)`` to the
    world; the velocity is ``J v`` with the linear rows of eq 3.2. Scalars: this runs every
    interaction sample, where numpy's per-call overhead on 3-vectors costs more.
    """
    ql, vl = q.tolist(), v.tolist()
    tips = np.empty((2, 3))
    vtips = []
    for i in (0, 1):
        a = i * N_ARM_JOINTS
        s1, c1 = math.sin(ql[a]), math.cos(ql[a])
        s2, c2 = math.sin(ql[a + 1]), math.cos(ql[a + 1])
        q4, v1, v2, v4 = ql[a + 3], vl[a], vl[a + 1], vl[a + 3]
        tips[i, 0] = trocars[i, 0] + q4 * (c1 * s2)
        tips[i, 1] = trocars[i, 1] + q4 * s1
        tips[i, 2] = trocars[i, 2] + q4 * (-(c1 * c2))
        vtips.append(np.array([-q4 * s1 * s2 * v1 + q4 * c1 * c2 * v2 + c1 * s2 * v4,
                               q4 * c1 * v1 + s1 * v4,
                               q4 * s1 * c2 * v1 + q4 * c1 * s2 * v2 - c1 * c2 * v4]))
    return tips, vtips


def _checked_inputs(x: np.ndarray, tools) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    """Joint positions and velocities (10 + 10, project order) and the rounded tool indices;
    ``ValueError`` for a state that is not 20 finite numbers or a tool index that is not finite."""
    x = np.asarray(x, float)
    if x.shape != (2 * N_JOINTS,) or not all_finite(x):
        raise ValueError(f"state = {x.tolist()}: must be 20 finite numbers (q, v in project order)")
    if not all(math.isfinite(float(i)) for i in tools):
        raise ValueError(f"tool_id = {list(tools)}: must be finite tool indices")
    return x[:N_JOINTS], x[N_JOINTS:], tuple(int(round(float(i))) for i in tools)


class _Sample:
    """What one sample builds from the previous state ``prev``: its events and the triggers
    latched this sample (``active``), and working copies of holds, arming, clips, division,
    zone time (s) and smoke. Local to one :meth:`PatientModel.update` call."""

    def __init__(self, prev: InteractionState, t: float):
        self.prev = prev
        self.t = float(t)
        self.dt = t - prev.time if prev.time >= 0 else 0.0  # keeps the type of ``t``
        self.events: list[Event] = []
        self.active: set[str] = set()
        self.holds = list(prev.holds)
        self.armed = list(prev.armed)
        self.clips = list(prev.clips)
        self.divided_at = prev.divided_at
        self.zone_time = prev.zone_time_s
        self.smoke, self.smoke_at = False, prev.smoke_at

    def emit(self, kind: str, arm: str, pos, **info) -> None:
        """Append an event at this sample's time (``pos`` world, m)."""
        self.events.append(Event(self.t, kind, arm, tuple(float(c) for c in pos), info))

    def rising(self, key: str, cond: bool, hold: bool | None = None) -> bool:
        """True when ``cond`` starts; the trigger stays latched while ``hold`` (default ``cond``)."""
        was = key in self.prev.active
        if cond or (was and (cond if hold is None else hold)):
            self.active.add(key)
        return cond and not was
