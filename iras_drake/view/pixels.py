"""Reading a rendered view by colour (pure numpy): which pixels show a surface of a given colour.

Shading changes a surface's brightness, not its hue, so a surface is found by hue (within a
tolerance) and saturation (at least a floor); the anatomy's colours and the cavity's were chosen
apart in hue and saturation (:mod:`iras_drake.patient.anatomy`) so the organs can be told from
the cavity wall.
"""

from __future__ import annotations

import colorsys

import numpy as np


def hue_sat(img: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hue (deg), saturation and value of an (H, W, 3) image with values in [0, 1]."""
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    mx, mn = img.max(axis=-1), img.min(axis=-1)
    c = mx - mn
    sat = np.where(mx > 0, c / np.maximum(mx, 1e-9), 0.0)
    safe = np.maximum(c, 1e-9)
    hue = np.where(mx == r, ((g - b) / safe) % 6.0,
                   np.where(mx == g, (b - r) / safe + 2.0, (r - g) / safe + 4.0)) * 60.0
    return hue, sat, mx


def colour_mask(img: np.ndarray, rgb, hue_tol_deg: float = 12.0, min_sat: float = 0.45,
                min_val: float = 0.08) -> np.ndarray:
    """Pixels of ``img`` (H, W, 3 in [0, 1]; uint8 is scaled) with the hue of ``rgb``."""
    img = np.asarray(img)
    if img.dtype == np.uint8:
        img = img.astype(float) / 255.0
    hue, sat, val = hue_sat(img[..., :3])
    h0 = colorsys.rgb_to_hsv(*rgb[:3])[0] * 360.0
    dh = np.abs((hue - h0 + 180.0) % 360.0 - 180.0)
    return (dh <= hue_tol_deg) & (sat >= min_sat) & (val >= min_val)


def any_colour_mask(img: np.ndarray, colours, hue_tol_deg: float = 12.0, min_sat: float = 0.45) -> np.ndarray:
    """Pixels showing any of ``colours``."""
    out = np.zeros(np.asarray(img).shape[:2], bool)
    for rgb in colours:
        out |= colour_mask(img, rgb, hue_tol_deg, min_sat)
    return out
