"""Lottie (Bodymovin JSON): one shape layer per glyph, its outline as path keyframes over the loop.

Each glyph's layer holds one group: a path (`sh`) per contour, then one fill whose rule (`r`: 1
nonzero, 2 even-odd) the players apply to all the group's paths together, so counters stay holes.
Keys sit on whole frames, linearly eased, and the loop's last key (at `op`) repeats its first, so
the player's wrap from the last frame to the first is seamless; an action's last key (at `op`, its
length) is its last pose, where a player set not to loop stops. Fewer keys are kept where linear
interpolation between them stays within `tolerance` px of every dropped frame's control points,
and runs of the modal letter's many short segments become single cubics within it (`simplified`).
"""
from __future__ import annotations

import json

import numpy as np

from .frames import DEFAULT_TOLERANCE, GlyphFrames, Loop, key_frames, simplified, write_text_atomic

LOTTIE_VERSION = "5.7.4"
FILL_RULE_CODES = {"nonzero": 1, "evenodd": 2}
DIGITS = 2  # decimals of a px: 0.005 px at most, far below a pixel's antialiasing
LINEAR_OUT, LINEAR_IN = {"x": [0], "y": [0]}, {"x": [1], "y": [1]}


def _static(value):
    return {"a": 0, "k": value}


def _transform() -> dict:
    return {"o": _static(100), "r": _static(0), "p": _static([0, 0, 0]), "a": _static([0, 0, 0]),
            "s": _static([100, 100, 100])}


def _path_shape(contour: np.ndarray) -> dict:
    """One frame of a contour (n, 4, 2) as Lottie's path: vertices and tangents relative to them."""
    v = contour[:, 0]
    out = contour[:, 1] - v
    into = np.roll(contour[:, 2], 1, axis=0) - v  # the incoming handle comes from the previous segment

    def pairs(a):
        # rounded floats print shortest (12.35, not 12.3499…): the file stays small
        return np.round(a, DIGITS).tolist()

    return {"c": True, "v": pairs(v), "i": pairs(into), "o": pairs(out)}


def _animated_path(contour: np.ndarray, keys: np.ndarray) -> dict:
    frames = len(contour)
    if len(keys) == 2 and np.array_equal(contour, contour[:1].repeat(frames, 0)):
        return _static(_path_shape(contour[0]))
    return {"a": 1, "k": [{"t": int(k), "s": [_path_shape(contour[k % frames])],
                           **({"o": LINEAR_OUT, "i": LINEAR_IN} if k < keys[-1] else {})} for k in keys]}


def glyph_layer(glyph: GlyphFrames, index: int, frames: int, tolerance: float, loops: bool = True) -> dict:
    keys = key_frames(glyph.contours, tolerance, loops)
    items = [{"ty": "sh", "nm": f"contour {k}", "ks": _animated_path(c, keys)} for k, c in enumerate(glyph.contours)]
    items.append({"ty": "fl", "nm": "fill", "c": _static([*map(float, glyph.fill), 1.0]), "o": _static(100),
                  "r": FILL_RULE_CODES[glyph.fill_rule]})
    items.append({"ty": "tr", "nm": "transform", **_transform()})
    return {"ddd": 0, "ind": index + 1, "ty": 4, "nm": glyph.name, "sr": 1, "ks": _transform(), "ao": 0,
            "shapes": [{"ty": "gr", "nm": glyph.name, "it": items}],
            "ip": 0, "op": frames, "st": 0, "bm": 0}


def lottie_document(loop: Loop, name: str = "Modal typography", tolerance: float = DEFAULT_TOLERANCE) -> dict:
    """The Lottie document of `loop` (layers listed top first: the first glyph is drawn on top),
    its segments merged and keys dropped within `tolerance` px (0: exactly every segment and frame)."""
    loop = simplified(loop, tolerance)
    return {"v": LOTTIE_VERSION, "fr": loop.fps, "ip": 0, "op": loop.length, "w": loop.width, "h": loop.height,
            "nm": name, "ddd": 0, "assets": [],
            "layers": [glyph_layer(g, i, loop.length, tolerance, loop.loops) for i, g in enumerate(loop.glyphs)]}


def lottie_text(loop: Loop, name: str = "Modal typography", tolerance: float = DEFAULT_TOLERANCE) -> str:
    return json.dumps(lottie_document(loop, name, tolerance), separators=(",", ":"))


def write_lottie(loop: Loop, path, name: str = "Modal typography", tolerance: float = DEFAULT_TOLERANCE):
    return write_text_atomic(path, lottie_text(loop, name, tolerance), ".json")
