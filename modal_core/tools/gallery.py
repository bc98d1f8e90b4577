"""Pictures a designer looks at first: a letter's parts in colour, every mode played both ways,
and sheets of motions (presets × letters) frame by frame."""
from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.patches import PathPatch  # noqa: E402
from matplotlib.path import Path  # noqa: E402

from ..geometry.outline import CANVAS_SIZE
from ..geometry.parts import PART_COLOURS
from ..modes.basis import ModalBasis
from ..modes.curve_modes import ModalCurve

SHOWN_SLIDER = 1.0  # each mode is shown with its slider at ±this
FRAME_STEP = 0.92  # of the canvas between a motion sheet's frames: a wide W (272 px) does not touch its neighbour


def _compound_path(rings: list[np.ndarray]) -> Path:
    verts, codes = [], []
    for ring in rings:
        verts += [*ring, ring[0]]
        codes += [Path.MOVETO] + [Path.LINETO] * (len(ring) - 1) + [Path.CLOSEPOLY]
    return Path(np.asarray(verts), codes)


def _frame(ax, title: str):
    ax.set_xlim(0, CANVAS_SIZE)
    ax.set_ylim(CANVAS_SIZE, 0)  # canvas y points down
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    ax.set_title(title, fontsize=8)


def draw_parts(ax, basis: ModalBasis, title: str | None = None):
    mesh, parts = basis.mesh, basis.partition
    tri_label = np.array([np.bincount(corner_labels, minlength=parts.n_parts).argmax()
                          for corner_labels in parts.vertex_labels[mesh.triangles]])
    colours = [PART_COLOURS[k % len(PART_COLOURS)] for k in tri_label]
    ax.add_collection(PolyCollection(mesh.vertices[mesh.triangles], facecolors=colours,
                                     edgecolors="white", linewidths=0.2))
    ax.add_patch(PathPatch(_compound_path(basis.outline.flatten(16)), fill=False, lw=0.8, ec="black"))
    ax.scatter(*parts.seeds.T, s=10, c="black", zorder=3)
    for k, name in enumerate(parts.names):
        ax.plot([], [], "s", color=PART_COLOURS[k % len(PART_COLOURS)], label=name)
    ax.legend(loc="lower center", fontsize=5, ncol=2, frameon=False, bbox_to_anchor=(0.5, -0.02))
    _frame(ax, title or f"{basis.letter or '?'}: {parts.n_parts} parts, {basis.mesh.n_vertices} vertices")


def draw_mode(ax, curve: ModalCurve, mode: int, slider: float = SHOWN_SLIDER):
    """One mode with its slider at −slider (blue) and +slider (orange) over the rest (grey)."""
    alpha = np.zeros((3, curve.basis.n_modes))
    alpha[1, mode], alpha[2, mode] = -slider * curve.key_units[mode], slider * curve.key_units[mode]
    frames = curve.drawn(alpha)
    ax.add_patch(PathPatch(_compound_path([f[0] for f in frames]), fill=False, lw=0.5, ec="0.6"))
    for t, colour in ((1, "#4363d8"), (2, "#f58231")):
        ax.add_patch(PathPatch(_compound_path([f[t] for f in frames]), fc=colour, ec=colour, alpha=0.45, lw=0.5))
    _frame(ax, curve.basis.modes[mode].name)


def mode_gallery(curve: ModalCurve, out_path, columns: int = 6, dpi: int = 110):
    """Parts, then every mode as its slider plays it at ±SHOWN_SLIDER (blue −, orange +, grey rest)."""
    basis = curve.basis
    cells = 1 + basis.n_modes
    rows = math.ceil(cells / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(columns * 1.9, rows * 2.0))
    axes = np.atleast_1d(axes).ravel()
    draw_parts(axes[0], basis)
    for m in range(basis.n_modes):
        draw_mode(axes[m + 1], curve, m)
    for ax in axes[cells:]:
        ax.axis("off")
    fig.suptitle(f"{basis.letter or '?'} — {basis.n_modes} modes, each slider at ±{SHOWN_SLIDER:g}", fontsize=10)
    fig.tight_layout()
    fig.savefig(out_path, dpi=dpi)
    plt.close(fig)


def motion_sheet(rows: list[tuple[str, list[tuple[str, list[list[np.ndarray]]]]]], out_path, dpi: int = 100):
    """A grid of motions: per row (a label and its cells), per cell (a title and its frames), each
    frame a list of closed rings in canvas px, filled by the even-odd rule; the frames of a cell
    stand side by side, so lumps, notches and pinches show from frame to frame."""
    n_cols = max(len(cells) for _, cells in rows)
    n_frames = max(len(frames) for _, cells in rows for _, frames in cells)
    fig, axes = plt.subplots(len(rows), n_cols, figsize=(n_cols * 0.85 * n_frames, len(rows) * 0.9), squeeze=False)
    for r, (label, cells) in enumerate(rows):
        for c, (title, frames) in enumerate(cells):
            ax = axes[r, c]
            for i, rings in enumerate(frames):
                shifted = [ring + [i * CANVAS_SIZE * FRAME_STEP, 0] for ring in rings]
                ax.add_patch(PathPatch(_compound_path(shifted), fc="#222222", ec="none"))
            ax.set_xlim(0, CANVAS_SIZE * (FRAME_STEP * (n_frames - 1) + 1))
            ax.set_ylim(CANVAS_SIZE * 0.9, CANVAS_SIZE * 0.1)
            ax.set_aspect("equal")
            ax.axis("off")
            if r == 0:
                ax.set_title(title, fontsize=9)
        axes[r, 0].text(-0.02, 0.5, label, transform=axes[r, 0].transAxes, ha="right", va="center", fontsize=10)
        for ax in axes[r, len(cells):]:
            ax.axis("off")
    fig.tight_layout(pad=0.3)
    fig.savefig(out_path, dpi=dpi)
    plt.close(fig)


def parts_sheet(bases: list[ModalBasis], out_path, columns: int = 9, dpi: int = 100):
    """Many letters' partitions on one page, to check the part table across a typeface."""
    rows = math.ceil(len(bases) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(columns * 1.6, rows * 1.75))
    axes = np.atleast_1d(axes).ravel()
    for ax, basis in zip(axes, bases):
        draw_parts(ax, basis, title=basis.letter)
    for ax in axes[len(bases):]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(out_path, dpi=dpi)
    plt.close(fig)
