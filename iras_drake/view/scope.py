"""The laparoscope: a camera port, a 0 deg or 30 deg scope about it, and the pinhole camera model
(pure numpy, no Drake; SI units, angles in rad).

Pose about the scope's own trocar, as the instruments' eq 3.1: the shaft points along
``d = R_WT (c1 s2, -s1, c1 c2)`` with pitch q1 = ``pitch_rad`` and yaw q2 = ``yaw_rad`` in the
port's trocar frame (z into the patient, ``R_WT = diag(1, -1, -1)``; positive pitch tilts the
scope towards the patient's head, +y), and the objective sits ``insertion_m`` along it. A 0 deg
scope looks along the shaft; a 30 deg scope looks 30 deg off it towards its light post, which
the assistant turns about the shaft by ``roll_rad`` (0: the view tilts down, towards the
patient's back). The camera head is held level whatever the roll: the image's x axis stays
horizontal (perpendicular to world z), so the horizon is level -- the assistant's job with an
oblique scope. Camera frame as Drake's: x right, y down, z along the view.

Pinhole model: focal length ``f = (h / 2) / tan(fov_y / 2)`` px, principal point at the image
centre ``((w - 1) / 2, (h - 1) / 2)`` (pixel centres at integer coordinates, as
``pydrake.systems.sensors.CameraInfo(w, h, fov_y)``).

``schedule``: the camera assistant moves the scope through keyframes (time, pose), linearly
interpolated, held before the first and after the last; empty: the scope is held fixed.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from iras_drake.config import check, check_nonneg, check_positive
from iras_drake.errors import ConfigError

#: Rotation of a trocar frame in the world frame (z into the patient), as the instruments'.
R_WORLD_TROCAR = np.diag([1.0, -1.0, -1.0])
SCOPE_ANGLES_RAD = {"0deg": 0.0, "30deg": math.radians(30.0)}
#: Travel of the scope about its port: pitch and yaw as the instruments' (Fig 3-3), insertion.
MAX_TILT_RAD = math.radians(60.0)
MAX_INSERTION_M = 0.35
FOV_RANGE_RAD = (math.radians(10.0), math.radians(120.0))
NEAR_RANGE_M = (0.001, 0.05)
MAX_FAR_M = 2.0


@dataclass
class ScopePose:
    """The scope about its port at ``time_s`` (s): pitch, yaw (rad, eq 3.1 convention),
    insertion (m), the light post's roll about the shaft (rad; matters for the 30 deg scope)."""

    time_s: float = 0.0
    pitch_rad: float = 0.795
    yaw_rad: float = 0.0
    insertion_m: float = 0.11
    roll_rad: float = 0.0

    def check(self, where: str) -> None:
        """Range checks; ``where`` prefixes the field names in the error."""
        check_nonneg(f"{where}.time_s", self.time_s)
        for name in ("pitch_rad", "yaw_rad"):
            v = getattr(self, name)
            check(isinstance(v, int | float) and abs(v) <= MAX_TILT_RAD, f"{where}.{name}", v,
                  f"must be within +-{MAX_TILT_RAD:.3f} rad (60 deg) of the port's axis")
        check(isinstance(self.insertion_m, int | float) and 0.0 < self.insertion_m <= MAX_INSERTION_M,
              f"{where}.insertion_m", self.insertion_m, f"must be in (0, {MAX_INSERTION_M}] m")
        check(isinstance(self.roll_rad, int | float) and abs(self.roll_rad) <= math.pi + 1e-9,
              f"{where}.roll_rad", self.roll_rad, "must be in [-pi, pi]")


@dataclass
class VideoConfig:
    """Video of the laparoscope with every trial: ``rate_hz`` frames a second of simulated time,
    ``width`` x ``height`` px, ``codec`` (h264: small files; ffv1: lossless), ``crf`` (h264
    quality, 0 lossless .. 51; 18-23 looks clean). Off unless ``enabled``. ``process``: render
    in a separate process (the loop only hands over the joint positions; the frames are the
    same), else in the loop."""

    enabled: bool = False
    rate_hz: float = 10.0
    width: int = 640
    height: int = 480
    codec: Literal["h264", "mpeg4", "ffv1"] = "h264"
    crf: int = 20
    process: bool = True

    def __post_init__(self) -> None:
        check_positive("laparoscope.video.rate_hz", self.rate_hz)
        check(self.rate_hz <= 60.0, "laparoscope.video.rate_hz", self.rate_hz, "must be <= 60 Hz")
        _check_size("laparoscope.video", self.width, self.height)
        check(isinstance(self.crf, int) and 0 <= self.crf <= 51, "laparoscope.video.crf", self.crf,
              "must be an integer in [0, 51]")


def _check_size(where: str, width: int, height: int) -> None:
    for name, v, hi in (("width", width, 3840), ("height", height, 2160)):
        check(isinstance(v, int) and 32 <= v <= hi, f"{where}.{name}", v,
              f"must be an integer in [32, {hi}] px")
    check(width % 2 == 0 and height % 2 == 0, f"{where}.width", [width, height],
          "width and height must be even (video encoders need it)")


@dataclass
class LaparoscopeConfig:
    """The laparoscope of a scenario (see the module docstring); units m, rad, px.

    The default is a 30 deg scope in a port 0.10 m caudal of the instrument ports, looking down
    at the Calot triangle (the Hartmann's pouch, the cystic duct and artery, the instruments'
    tips) under the liver's edge, 0.10 m away (``aim(port, (0, 0.005, -0.172), 0.11, "30deg")``).

    ``port``: the camera trocar (world, m; default below the umbilicus, caudal to the instrument
    ports); ``scope``: ``0deg`` or ``30deg``; ``fov_y_rad``: vertical field of view;
    ``near_m``/``far_m``: clipping range; ``pose``: the scope's pose about its port, ``schedule``
    the camera assistant's keyframes (empty: held at ``pose``); ``width``/``height`` the camera
    image; ``meshcat_follows``: Meshcat's camera is the laparoscope's (the outside view one
    button away); ``video``: recording with every trial.
    """

    port: list[float] = field(default_factory=lambda: [0.0, -0.10, 0.0])
    scope: Literal["0deg", "30deg"] = "30deg"
    fov_y_rad: float = math.radians(70.0)
    near_m: float = 0.005
    far_m: float = 0.5
    pose: ScopePose = field(default_factory=ScopePose)
    schedule: list[ScopePose] = field(default_factory=list)
    width: int = 640
    height: int = 480
    meshcat_follows: bool = True
    video: VideoConfig = field(default_factory=VideoConfig)

    def __post_init__(self) -> None:
        check(len(self.port) == 3 and all(math.isfinite(x) for x in self.port), "laparoscope.port",
              self.port, "must be 3 finite numbers (m)")
        lo, hi = FOV_RANGE_RAD
        check(isinstance(self.fov_y_rad, int | float) and lo <= self.fov_y_rad <= hi,
              "laparoscope.fov_y_rad", self.fov_y_rad,
              f"must be in [{lo:.3f}, {hi:.3f}] rad (10 to 120 deg)")
        check(isinstance(self.near_m, int | float) and NEAR_RANGE_M[0] <= self.near_m <= NEAR_RANGE_M[1],
              "laparoscope.near_m", self.near_m, f"must be in [{NEAR_RANGE_M[0]}, {NEAR_RANGE_M[1]}] m")
        check(isinstance(self.far_m, int | float) and self.near_m < self.far_m <= MAX_FAR_M,
              "laparoscope.far_m", self.far_m, f"must be in (near_m = {self.near_m}, {MAX_FAR_M}] m")
        _check_size("laparoscope", self.width, self.height)
        self.pose.check("laparoscope.pose")
        for k, p in enumerate(self.schedule):
            p.check(f"laparoscope.schedule[{k}]")
            if k:
                check(p.time_s > self.schedule[k - 1].time_s, f"laparoscope.schedule[{k}].time_s", p.time_s,
                      "keyframe times must increase")

    @property
    def scope_angle_rad(self) -> float:
        """The scope's viewing angle off its shaft, rad."""
        return SCOPE_ANGLES_RAD[self.scope]

    def pose_at(self, t: float) -> ScopePose:
        """The scope's pose at time ``t`` (s): the schedule interpolated, or the fixed pose."""
        keys = self.schedule
        if not keys:
            return self.pose
        if t <= keys[0].time_s:
            return keys[0]
        if t >= keys[-1].time_s:
            return keys[-1]
        k = int(np.searchsorted([p.time_s for p in keys], t, side="right")) - 1
        a, b = keys[k], keys[k + 1]
        s = (t - a.time_s) / (b.time_s - a.time_s)
        return ScopePose(t, *[(1 - s) * getattr(a, n) + s * getattr(b, n)
                              for n in ("pitch_rad", "yaw_rad", "insertion_m", "roll_rad")])

    def poses(self) -> list[ScopePose]:
        """Every pose the scope takes a stand at: the keyframes, or the fixed pose."""
        return list(self.schedule) or [self.pose]

    def camera(self, width: int | None = None, height: int | None = None) -> PinholeCamera:
        """The camera model at ``width`` x ``height`` (default: the config's image size)."""
        return PinholeCamera(width or self.width, height or self.height, self.fov_y_rad, self.near_m,
                             self.far_m)

    def camera_pose(self, t: float = 0.0) -> np.ndarray:
        """World-from-camera transform (4x4, m) at time ``t``."""
        return scope_camera_pose(np.asarray(self.port, float), self.pose_at(t), self.scope_angle_rad)


def shaft_direction(pitch: float, yaw: float) -> np.ndarray:
    """Unit shaft direction in the world (eq 3.1's tip direction, mapped by ``R_WT``)."""
    c1, s1, c2, s2 = math.cos(pitch), math.sin(pitch), math.cos(yaw), math.sin(yaw)
    return R_WORLD_TROCAR @ np.array([c1 * s2, -s1, c1 * c2])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def view_direction(d: np.ndarray, angle: float, roll: float) -> np.ndarray:
    """The direction a scope of viewing ``angle`` (rad) sees along, its shaft along ``d``, its
    light post turned by ``roll`` (0: tilted towards world -z)."""
    if angle == 0.0:
        return d
    down = np.array([0.0, 0.0, -1.0])
    perp = down - (down @ d) * d
    if np.linalg.norm(perp) < 1e-9:  # a vertical shaft: tilt towards +y at roll 0
        perp = np.array([0.0, 1.0, 0.0]) - d[1] * d
    perp = _unit(perp)
    side = np.cross(d, perp)
    tilt = math.cos(roll) * perp + math.sin(roll) * side
    return _unit(math.cos(angle) * d + math.sin(angle) * tilt)


def level_camera_rotation(view: np.ndarray) -> np.ndarray:
    """World-from-camera rotation with z along ``view``, x horizontal (level horizon), y down."""
    z = _unit(np.asarray(view, float))
    x = np.cross(z, [0.0, 0.0, 1.0])
    if np.linalg.norm(x) < 1e-9:  # looking straight up or down: the patient's head at the top
        x = np.cross(z, [0.0, 1.0, 0.0])
    x = _unit(x)
    return np.column_stack([x, np.cross(z, x), z])


def scope_camera_pose(port: np.ndarray, pose: ScopePose, angle: float) -> np.ndarray:
    """World-from-camera transform (4x4) of a scope of viewing ``angle`` at ``pose`` in ``port``."""
    d = shaft_direction(pose.pitch_rad, pose.yaw_rad)
    x = np.eye(4)
    x[:3, :3] = level_camera_rotation(view_direction(d, angle, pose.roll_rad))
    x[:3, 3] = np.asarray(port, float) + pose.insertion_m * d
    return x


@dataclass(frozen=True)
class PinholeCamera:
    """A pinhole camera: ``width`` x ``height`` px, vertical field of view (rad), clipping (m)."""

    width: int
    height: int
    fov_y_rad: float
    near_m: float
    far_m: float

    @property
    def focal_px(self) -> float:
        """Focal length, px."""
        return 0.5 * self.height / math.tan(0.5 * self.fov_y_rad)

    @property
    def centre_px(self) -> tuple[float, float]:
        """Principal point (column, row), px."""
        return 0.5 * self.width - 0.5, 0.5 * self.height - 0.5

    def project(self, world_from_camera: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2: column, row) of world points (N, 3) and their depth along the view (N,) m."""
        x = np.asarray(world_from_camera, float)
        p = (np.atleast_2d(points) - x[:3, 3]) @ x[:3, :3]  # = R^T (p - o): camera frame
        z = p[:, 2]
        zs = np.where(np.abs(z) > 1e-12, z, 1e-12)
        cx, cy = self.centre_px
        uv = np.stack([cx + self.focal_px * p[:, 0] / zs, cy + self.focal_px * p[:, 1] / zs], axis=1)
        return uv, z

    def in_view(self, world_from_camera: np.ndarray, points: np.ndarray) -> np.ndarray:
        """Which points lie inside the frustum (in the image, within the clipping range)."""
        uv, z = self.project(world_from_camera, points)
        return ((z >= self.near_m) & (z <= self.far_m) & (uv[:, 0] >= -0.5) & (uv[:, 0] <= self.width - 0.5)
                & (uv[:, 1] >= -0.5) & (uv[:, 1] <= self.height - 0.5))


def check_view(config: LaparoscopeConfig, anatomy_points: np.ndarray,
               min_fraction: float = 0.0) -> list[float]:
    """Refuse a scope pose that shows nothing of the anatomy (a :class:`ConfigError` naming the
    pose), before a session starts; returns the fraction of ``anatomy_points`` (N, 3, m: organ
    surface samples) in view at each pose the scope takes (the fixed pose or each keyframe).

    Occlusion is ignored: this is the frustum test, which catches a camera looking away, a
    clipping range that cuts the organs off, or a port on the wrong side.
    """
    cam = config.camera()
    fracs = []
    for k, pose in enumerate(config.poses()):
        where = f"laparoscope.schedule[{k}]" if config.schedule else "laparoscope.pose"
        x = scope_camera_pose(np.asarray(config.port, float), pose, config.scope_angle_rad)
        frac = float(cam.in_view(x, anatomy_points).mean()) if len(anatomy_points) else 0.0
        if frac <= min_fraction:
            d = shaft_direction(pose.pitch_rad, pose.yaw_rad)
            raise ConfigError(
                f"{where} = (pitch {pose.pitch_rad:.3f} rad, yaw {pose.yaw_rad:.3f} rad, insertion "
                f"{pose.insertion_m:.3f} m, roll {pose.roll_rad:.3f} rad; shaft direction "
                f"{np.round(d, 3).tolist()}, port {config.port}, clipping {config.near_m}-{config.far_m} m): "
                "the laparoscope sees none of the anatomy; aim it at the organs")
        fracs.append(frac)
    return fracs


def aim(port, target, insertion_m: float, scope: str = "0deg", roll_rad: float = 0.0) -> ScopePose:
    """The pose whose view passes through ``target`` (m) with the objective ``insertion_m`` into
    the port (pitch and yaw solved by least squares on the view's miss)."""
    from scipy.optimize import least_squares

    port, target = np.asarray(port, float), np.asarray(target, float)
    angle = SCOPE_ANGLES_RAD[scope]

    def miss(x: np.ndarray) -> np.ndarray:
        d = shaft_direction(x[0], x[1])
        v = view_direction(d, angle, roll_rad)
        return _unit(target - (port + insertion_m * d)) - v

    d0 = R_WORLD_TROCAR @ _unit(target - port)
    x0 = np.array([-math.asin(np.clip(d0[1], -1, 1)), math.atan2(d0[0], d0[2])])
    sol = least_squares(miss, x0, bounds=([-MAX_TILT_RAD] * 2, [MAX_TILT_RAD] * 2))
    return ScopePose(0.0, float(sol.x[0]), float(sol.x[1]), insertion_m, roll_rad)


def frames_per_second_affordable(frame_cost_s: float, sim_cost_per_s: float, rate_hz: float,
                                 realtime_rate: float = 1.0) -> bool:
    """Whether a session paced to ``realtime_rate`` x the wall clock can render ``rate_hz`` frames
    a simulated second at ``frame_cost_s`` each, on top of ``sim_cost_per_s`` (wall s per
    simulated s of the loop without video)."""
    return realtime_rate * (sim_cost_per_s + rate_hz * frame_cost_s) <= 1.0


def warn_if_video_too_fast(frame_cost_s: float, sim_cost_per_s: float, rate_hz: float,
                           realtime_rate: float = 1.0) -> bool:
    """Warn (``UserWarning``) before a wall-clock-paced session whose video rate the machine
    cannot keep; returns whether it can."""
    ok = frames_per_second_affordable(frame_cost_s, sim_cost_per_s, rate_hz, realtime_rate)
    if not ok:
        most = max(0.0, (1.0 / realtime_rate - sim_cost_per_s) / max(frame_cost_s, 1e-9))
        warnings.warn(
            f"laparoscope.video.rate_hz = {rate_hz}: a frame costs {frame_cost_s * 1e3:.0f} ms and the "
            f"loop {sim_cost_per_s:.2f} s per simulated s, so this machine keeps at most {most:.1f} Hz "
            f"at {realtime_rate}x real time; the session will fall behind the wall clock",
            UserWarning, stacklevel=2)
    return ok
