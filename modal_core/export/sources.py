"""Where frames come from without Blender: a modal curve under a drive, or a backend job's result.

`result.json` is checked against the job it came from (`job.json` beside it, which holds the
basis): the same modes, canvas transform and contour structure, and frames that are exactly its
base outline moved by its own drive on that basis. A result copied next to another job's file,
edited by hand or cut short fails here, before any file is written.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..drive.periodic import Drive
from ..geometry.outline import Outline
from ..metrics.clip import ClipError, clip_from_dict, cubic_segments
from ..modes.curve_modes import ModalCurve
from .frames import ExportError, GlyphFrames

JOB_FILE = "job.json"  # the backend's job folder: job.json beside result.json (sds_backend.protocol)
DRIVE_TOLERANCE = 0.01  # canvas px: the backend writes float32 frames, 1e-5 px off at 320 px


def curve_frames(curve: ModalCurve, drive: Drive | None, frames: int, name: str,
                 fill=(0.0, 0.0, 0.0), offset=(0.0, 0.0)) -> GlyphFrames:
    """A modal curve over one loop of `frames` (source units, y up); without a drive, a still."""
    n_modes = len(curve.key_units)
    alphas = drive.coefficients(drive.loop_times(frames)) if drive is not None else np.zeros((1, n_modes))
    per_frame = [Outline.from_bezier_points(curve.control_points(a), curve.outline.fill_rule).contours for a in alphas]
    contours = [np.stack([f[k] for f in per_frame]) + np.asarray(offset, float) for k in range(len(per_frame[0]))]
    return GlyphFrames(name, contours, tuple(fill), curve.outline.fill_rule)


def _read(path: Path, what: str):
    if not path.is_file():
        raise ExportError(f"{what} {str(path)!r} does not exist")
    try:
        return json.loads(path.read_bytes().decode("utf-8-sig"))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        raise ExportError(f"{str(path)!r} is not readable JSON ({type(exc).__name__}); pass the backend's "
                          f"{path.name} as it wrote it") from None


def result_frames(result_path, fill=(0.0, 0.0, 0.0)) -> GlyphFrames:
    """The frames of a backend result (canvas px, y down), checked against its job's basis."""
    result_path = Path(result_path)
    result = _read(result_path, "result file")
    job_path = result_path.with_name(JOB_FILE)
    if not job_path.is_file():
        raise ExportError(f"no {JOB_FILE} beside {str(result_path)!r}: the job holds the basis the result was "
                          "run on; export the result from its job folder")
    job = _read(job_path, "job file")
    try:
        clip = clip_from_dict(result if isinstance(result, dict) else None, result_path.name)
    except ClipError as exc:
        raise ExportError(f"{exc}") from None
    if not clip.cubic:
        raise ExportError(f"{result_path.name!r} is not a backend result (no 'protocol' field); export a "
                          "result.json that sds_backend wrote")
    _check_against_job(result, job, clip.points, clip.contour_ids, result_path.name)
    contours = cubic_segments(clip.points, clip.contour_ids)
    letter = result.get("letter") if isinstance(result.get("letter"), str) else "glyph"
    return GlyphFrames(letter, contours, tuple(fill), job["outline"].get("fill_rule", "nonzero"))


def _check_against_job(result: dict, job, points: np.ndarray, contour_ids: np.ndarray, name: str) -> None:
    mismatch = f"{name!r} does not match the basis in {JOB_FILE} beside it"
    try:
        sizes = [len(c) for c in job["outline"]["contours"]]
        modes = [m["name"] for m in job["basis"]["modes"]]
        displacements = np.asarray(job["basis"]["displacements"], float)
        settings = job.get("settings", {})
    except (KeyError, TypeError, ValueError):
        raise ExportError(f"{JOB_FILE} beside {name!r} is not a backend job (no outline, modes or displacements)") from None
    if np.bincount(contour_ids).tolist() != sizes:
        raise ExportError(f"{mismatch}: its contours have {np.bincount(contour_ids).tolist()} control points, the "
                          f"job's {sizes}; the result comes from another letter's job")
    if result.get("mode_names") != modes:
        raise ExportError(f"{mismatch}: its modes are not the job's; export the result from its own job folder")
    if result.get("transform") != job.get("transform"):
        raise ExportError(f"{mismatch}: its canvas transform differs from the job's")
    if "frames" in settings and settings["frames"] != len(points):
        raise ExportError(f"{mismatch}: it holds {len(points)} frames, the job asked for {settings['frames']}; "
                          "the run was cut short or the file edited: run the job again")
    try:
        base = np.concatenate([np.asarray(c, float) for c in result["base_outline"]])
        if result.get("free_table") is not None:
            alphas = np.asarray(result["free_table"], float)
        else:
            drive = Drive(result["amplitudes"], result["phases"], result["phase_group"], result["a_max"], result["speed"])
            alphas = drive.coefficients(drive.loop_times(len(points)))
        expected = base[None] + np.einsum("fm,mqd->fqd", alphas, displacements)
    except (KeyError, TypeError, ValueError) as exc:
        raise ExportError(f"{mismatch}: its drive or base outline cannot be played on the job's modes ({exc})") from None
    worst = float(np.abs(expected - points).max())
    if worst > DRIVE_TOLERANCE:
        frame = int(np.abs(expected - points).max(axis=(1, 2)).argmax())
        raise ExportError(f"{mismatch}: its frames are not its drive played on the job's modes (frame {frame} "
                          f"is {worst:.3g} px off); the file was edited or mixed from two runs: run the job again")
