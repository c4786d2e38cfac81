"""Trial: one recorded demonstration of both instruments, with its labels and metadata.

Field names follow the CRTK convention used by dVRK (``measured_js``, ``measured_cp``,
``setpoint_js``, ``measured_cf``). All arrays are SI and indexed by frame first:

==================  ==============  ===========================================================
field               shape           meaning
==================  ==============  ===========================================================
``time``            (N,)            s, strictly increasing
``measured_js``     (N, 10)         joint positions, project order (rad; m for translation)
``measured_jv``     (N, 10)         joint velocities (rad/s; m/s)
``setpoint_js``     (N, 10) / None  commanded joint positions, when a controller ran
``measured_cp``     (N, 2, 7)       tool-tip pose per arm in the world frame: x y z (m), qw qx qy qz
``measured_cf``     (N, 2, 6)       handle wrench per arm: fx fy fz (N), tx ty tz (N*m)
``footswitch``      (N,)            bool, cautery pedal pressed
``tool_id``         (N, 2)          int, index into :data:`TOOLS` per arm
``subtask``         (N,) / None     int label per frame (index into ``meta.subtask_names``), -1 unknown
``primitive``       (N, 2) / None   int label per frame and arm, -1 unknown
``primitive_frame`` (N,) / None     int label per frame for both arms (a bimanual gesture), -1 unknown
``patient_side``    (N, 2, 19)/None recorded patient-side kinematics per arm, source columns named in
                                    ``meta.extra["source_columns"]["patient_side"]`` (e.g. JIGSAWS)
``master_side``     (N, 2, 19)/None the same for the master side
``events``          list[Event]     surgical events, timestamped
``extra_arrays``    dict            optional further per-frame arrays ``(N, ...)`` (e.g. the raw
                                    JIGSAWS poses of an imported trial), float, SI
==================  ==============  ===========================================================
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Tool library indices used by ``tool_id`` (thesis Fig 5-4).
TOOLS: tuple[str, ...] = (
    "grasping_forceps",
    "hook_electrode",
    "curved_forceps",
    "clip_applicator",
    "scissors",
)


@dataclass
class Event:
    """A surgical event: ``kind`` such as ``grasp``, ``release``, ``cautery``, ``clip``, ``cut``,
    ``bleeding``, ``perfusion``; ``time`` in s; ``arm`` ``left``/``right``; ``position`` world m."""

    time: float
    kind: str
    arm: str = ""
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    info: dict = field(default_factory=dict)


@dataclass
class TrialMeta:
    """Who did what, how it was sampled, and where its subtasks begin.

    ``landmarks`` maps a name (e.g. ``"subtask_1_start"``) to a frame index; ``units`` names the
    unit of every array field; ``extra`` holds anything else (JSON-serialisable).
    """

    subject: str
    skill_level: str  # "expert", "intermediate", "novice", or a free label
    task: str  # "cholecystectomy", "tissue_division", "clip_deployment", JIGSAWS task names, ...
    trial_number: int
    rate_hz: float
    subtask_names: tuple[str, ...] = ()
    primitive_names: tuple[str, ...] = ()
    landmarks: dict[str, int] = field(default_factory=dict)
    units: dict[str, str] = field(
        default_factory=lambda: {
            "time": "s",
            "measured_js": "rad (translation: m)",
            "measured_jv": "rad/s (translation: m/s)",
            "setpoint_js": "rad (translation: m)",
            "measured_cp": "m, unit quaternion (w, x, y, z)",
            "measured_cf": "N, N*m",
        }
    )
    extra: dict = field(default_factory=dict)


@dataclass
class Trial:
    """One trial; see the module docstring for the fields and their units."""

    time: np.ndarray
    measured_js: np.ndarray
    measured_jv: np.ndarray
    measured_cp: np.ndarray
    measured_cf: np.ndarray
    footswitch: np.ndarray
    tool_id: np.ndarray
    meta: TrialMeta
    setpoint_js: np.ndarray | None = None
    subtask: np.ndarray | None = None
    primitive: np.ndarray | None = None
    primitive_frame: np.ndarray | None = None
    patient_side: np.ndarray | None = None
    master_side: np.ndarray | None = None
    events: list[Event] = field(default_factory=list)
    extra_arrays: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        """Number of frames."""
        return int(len(self.time))

    @property
    def duration_s(self) -> float:
        """Duration, s."""
        return float(self.time[-1] - self.time[0]) if len(self.time) else 0.0

    def frame_labels(self, layer: str) -> tuple[np.ndarray, bool] | None:
        """Labels of ``layer`` (``"primitive"`` or ``"subtask"``) and whether they are per frame.

        ``(labels (N,), True)`` for one label per frame (``subtask``, ``primitive_frame``),
        ``(labels (N, 2), False)`` for per-arm primitives, None when the trial has no such labels.
        """
        if layer == "subtask":
            return None if self.subtask is None else (self.subtask, True)
        if layer != "primitive":
            raise ValueError(f"layer = {layer!r}: expected 'primitive' or 'subtask'")
        if self.primitive_frame is not None:
            return self.primitive_frame, True
        return None if self.primitive is None else (self.primitive, False)

    def tip_positions(self) -> np.ndarray:
        """Tool-tip positions per arm, ``(N, 2, 3)`` m."""
        return self.measured_cp[..., :3]
