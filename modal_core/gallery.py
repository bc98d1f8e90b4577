"""Pictures a designer looks at first: a letter's parts in colour and every mode played both ways."""
from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PolyCollection  # noqa: E402
from matplotlib.patches import PathPatch  # noqa: E402
from matplotlib.path import Path  # noqa: E402

from .basis import ModalBasis  # noqa: E402
from .outline import CANVAS_SIZE  # noqa: E402
from .parts import PART_COLOURS  # noqa: E402

DISPLAY_AMPLITUDE = 8.0  # px of RMS displacement shown each way (a_max is 20.7)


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


def draw_mode(ax, basis: ModalBasis, mode: int, rings: list[np.ndarray], displacement: list[np.ndarray],
              amplitude: float = DISPLAY_AMPLITUDE):
    ax.add_patch(PathPatch(_compound_path(rings), fill=False, lw=0.5, ec="0.6"))
    for sign, colour in ((-1, "#4363d8"), (1, "#f58231")):
        moved = [r + sign * amplitude * d[:, :, mode] for r, d in zip(rings, displacement)]
        ax.add_patch(PathPatch(_compound_path(moved), fc=colour, ec=colour, alpha=0.45, lw=0.5))
    info = basis.modes[mode]
    _frame(ax, info.name)


def mode_gallery(basis: ModalBasis, out_path, columns: int = 6, dpi: int = 110):
    """Parts, then every mode at ±DISPLAY_AMPLITUDE px RMS (blue −, orange +, grey rest)."""
    rings = basis.outline.flatten(12)
    split = np.cumsum([len(r) for r in rings])[:-1]
    displacement = np.split(basis.at_points(np.vstack(rings)), split)
    cells = 1 + basis.n_modes
    rows = math.ceil(cells / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(columns * 1.9, rows * 2.0))
    axes = np.atleast_1d(axes).ravel()
    draw_parts(axes[0], basis)
    for m in range(basis.n_modes):
        draw_mode(axes[m + 1], basis, m, rings, displacement)
    for ax in axes[cells:]:
        ax.axis("off")
    fig.suptitle(f"{basis.letter or '?'} — {basis.n_modes} modes, shown at ±{DISPLAY_AMPLITUDE:g} px RMS", fontsize=10)
    fig.tight_layout()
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
