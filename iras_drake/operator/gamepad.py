"""The hand-held operator: a gamepad read by the browser's Gamepad API (pure Python, no Drake).

The gamepad page (``iras_drake/web/gamepad_page.html``) reads the first connected pad of the
``standard`` mapping and moves the teleoperation controls of
:func:`iras_drake.operator.browser_teleop.teleop_channel` over the project's control channel
(:mod:`iras_drake.web.control`: loopback, the run's secret, origin check), as the sliders do.
:data:`GAMEPAD_MAP` is the mapping, sent to the page as JSON:

- sticks (rate control): left stick x / y -> left yaw / pitch, right stick x / y -> right yaw /
  pitch, at ``rate`` display units per second at full deflection (dead zone :data:`DEAD_ZONE`);
- triggers (position control): left / right trigger -> left / right grasp, 0 (released) to the
  grasp's upper limit (fully pressed);
- D-pad up / down and Y / A -> left / right translation in / out; D-pad left / right and X / B ->
  left / right roll;
- Start / Back -> the ``Start trial`` / ``Stop trial`` buttons.
"""

from __future__ import annotations

from iras_drake.conventions import N_ARM_JOINTS
from iras_drake.operator.browser_teleop import BUTTON_START, BUTTON_STOP, joint_slider_name

#: Stick deflection below which nothing moves.
DEAD_ZONE = 0.12
#: Stick rates at full deflection: deg/s for pitch and yaw; button rates: mm/s and deg/s.
STICK_DEG_S = 40.0
TRANSLATION_MM_S = 40.0
ROLL_DEG_S = 90.0

# standard mapping: axes 0 LX, 1 LY, 2 RX, 3 RY; buttons 0 A, 1 B, 2 X, 3 Y, 6 LT, 7 RT, 8 Back,
# 9 Start, 12 up, 13 down, 14 left, 15 right
_PITCH, _YAW, _ROLL, _TRANS, _GRASP = range(N_ARM_JOINTS)


def _j(arm: int, joint: int) -> str:
    return joint_slider_name(arm * N_ARM_JOINTS + joint)


#: The mapping: ``axis`` (rate), ``trigger`` (position), ``buttons`` (rate: [minus, plus]) and
#: ``press`` (button -> channel button).
GAMEPAD_MAP = {
    "dead_zone": DEAD_ZONE,
    "axis": [
        {"index": 0, "control": _j(0, _YAW), "rate": STICK_DEG_S},
        {"index": 1, "control": _j(0, _PITCH), "rate": -STICK_DEG_S},  # stick up (negative y): pitch up
        {"index": 2, "control": _j(1, _YAW), "rate": STICK_DEG_S},
        {"index": 3, "control": _j(1, _PITCH), "rate": -STICK_DEG_S},
    ],
    "trigger": [
        {"index": 6, "control": _j(0, _GRASP)},
        {"index": 7, "control": _j(1, _GRASP)},
    ],
    "buttons": [
        {"minus": 13, "plus": 12, "control": _j(0, _TRANS), "rate": TRANSLATION_MM_S},
        {"minus": 0, "plus": 3, "control": _j(1, _TRANS), "rate": TRANSLATION_MM_S},
        {"minus": 14, "plus": 15, "control": _j(0, _ROLL), "rate": ROLL_DEG_S},
        {"minus": 2, "plus": 1, "control": _j(1, _ROLL), "rate": ROLL_DEG_S},
    ],
    "press": [{"index": 9, "button": BUTTON_START}, {"index": 8, "button": BUTTON_STOP}],
}



def gamepad_page() -> dict:
    """The :class:`~iras_drake.web.control.ControlServer` arguments that serve the gamepad page."""
    import json

    from iras_drake.web.control import GAMEPAD_PAGE

    return {"page": GAMEPAD_PAGE, "page_values": {"gamepad_map": json.dumps(GAMEPAD_MAP)}}


__all__ = ["GAMEPAD_MAP", "DEAD_ZONE", "gamepad_page"]
