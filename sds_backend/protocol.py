"""The job protocol between Blender (or any caller) and the backend process. Standard library only.

A job is a folder:

    job.json        what to do: caption, letter, the outline, the basis at its points, settings
    events.jsonl    every event the backend printed on stdout, one JSON object per line
    previews/       a strip of the current frames every `preview_every` steps (PNG)
    checkpoint.pt   the full optimizer state; `resume` continues from it bit-for-bit on the CPU
    cancel          created by the caller to stop the run at the next step (SIGTERM does the same)
    result.json     the learned drive, the sculpted base outline and the frames' outlines

Outlines are lists of closed contours; a contour is a list of [x, y] control points, three per
cubic segment (on-curve point, its outgoing handle, the next point's incoming handle), the
segment ending at the next segment's first point. Coordinates are canvas pixels (y down);
`transform` maps source units (font or Blender) to canvas: x_c = s·x + tx, y_c = −s·y + ty.
The basis may carry `amplitude_map` (n_modes × n_modes, upper triangular): the optimizer then
learns coordinates β through it (`ModalBasis.amplitude_map`: orthogonal within each phase group)
and plays, and returns, the modes' own amplitudes R⁻¹β.
"""
from __future__ import annotations

import copy
import json
import math
import os
from pathlib import Path

PROTOCOL_VERSION = 1

JOB_FILE = "job.json"
RESULT_FILE = "result.json"
EVENTS_FILE = "events.jsonl"
CHECKPOINT_FILE = "checkpoint.pt"
CANCEL_FILE = "cancel"
PREVIEW_DIR = "previews"

DEFAULT_MODEL = "ali-vilab/text-to-video-ms-1.7b"
PRIOR_KINDS = ("diffusion", "random_full", "target")
EVENT_KINDS = ("started", "step", "preview", "checkpoint", "done", "cancelled", "error")

DEFAULT_SETTINGS = {
    "steps": 1000,
    "motion_only_steps": 250,  # sculpting joins at this step
    "seed": 0,
    "frames": 16,
    "canvas": 320,
    "harmonics": 3,
    "speed": 1,
    "a_max": 20.7,
    "guidance_scale": 30.0,
    "timestep_range": [50, 949],
    "model_resolution": None,  # None: the model's own (UNet sample size × VAE scale, 256 for ModelScope)
    "learning_rates": {
        "amplitude": 0.30, "phase": 0.03, "motion_warmup": 200, "motion_final_fraction": 0.5,
        "shape": 1.1e-2, "shape_final": 4.4e-3, "shape_warmup": 300,
    },
    "loss_weights": {"sds": 1.0, "perceptual": 2000.0, "conformal": 2000.0, "edge": 100.0},
    "frozen_shape": False,
    "free_drive": False,  # ablation: a free coefficient per mode and frame instead of harmonics
    # the basis the job's modes were computed with (the paper's basis ablations), for the record
    "basis_options": {"orthogonalize": True, "global_only": False, "eigenmodes_per_part": 2},
    "prior": {
        "kind": "diffusion",  # diffusion (a local folder or hub id), random_full, target
        "model": DEFAULT_MODEL,
        "allow_download": False,
        "target": None,  # for kind "target": {"amplitudes": [[...]], "phases": [...]}
    },
    "device": "auto",  # auto, cpu, cuda
    "dtype": "auto",  # auto (fp16 on CUDA, float32 on CPU), float16, float32
    "preview_every": 50,
    "checkpoint_every": 50,
}


class ProtocolError(ValueError):
    """A job or result that does not follow the protocol; the message says what and how to fix it."""


# -- settings ---------------------------------------------------------------------------------
def merge_settings(overrides: dict | None) -> dict:
    """Defaults with `overrides` applied; an unknown key is an error, not silently ignored."""
    merged = copy.deepcopy(DEFAULT_SETTINGS)

    def apply(base: dict, new: dict, path: str):
        for key, value in new.items():
            if key not in base:
                raise ProtocolError(f"unknown setting {path}{key!r}; known: {', '.join(sorted(base))}")
            if isinstance(base[key], dict) and isinstance(value, dict):
                apply(base[key], value, f"{path}{key}.")
            else:
                base[key] = value

    apply(merged, overrides or {}, "")
    return merged


def _check_settings(s: dict) -> None:
    def positive_int(name, value):
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise ProtocolError(f"setting {name} must be a whole number ≥ 1, got {value!r}")

    for name in ("steps", "frames", "canvas", "harmonics", "speed", "preview_every", "checkpoint_every"):
        positive_int(name, s[name])
    if s["model_resolution"] is not None:
        positive_int("model_resolution", s["model_resolution"])
    if not isinstance(s["motion_only_steps"], int) or s["motion_only_steps"] < 0:
        raise ProtocolError("setting motion_only_steps must be a whole number ≥ 0")
    lo, hi = s["timestep_range"]
    if not (0 <= lo < hi < 1000):
        raise ProtocolError(f"timestep_range must satisfy 0 ≤ low < high < 1000, got {s['timestep_range']}")
    if s["prior"]["kind"] not in PRIOR_KINDS:
        raise ProtocolError(f"prior.kind must be one of {PRIOR_KINDS}, got {s['prior']['kind']!r}")
    if s["prior"]["kind"] == "target" and not s["prior"]["target"]:
        raise ProtocolError("prior.kind 'target' needs prior.target with the known drive's amplitudes and phases")
    if s["device"] not in ("auto", "cpu", "cuda"):
        raise ProtocolError(f"device must be auto, cpu or cuda, got {s['device']!r}")
    if s["dtype"] not in ("auto", "float16", "float32"):
        raise ProtocolError(f"dtype must be auto, float16 or float32, got {s['dtype']!r}")
    if not (isinstance(s["a_max"], (int, float)) and s["a_max"] > 0):
        raise ProtocolError("a_max must be a positive number of canvas pixels")


# -- jobs -------------------------------------------------------------------------------------
def new_job(*, caption: str, letter: str, contours, transform: dict, modes: list[dict],
            displacements, point_parts: list[int], part_names: list[str], settings: dict | None = None,
            amplitude_map=None) -> dict:
    """Assemble and check a job. `displacements[m][q]` is mode m's [dx, dy] at control point q.
    `amplitude_map` (optional, n_modes × n_modes, upper triangular): the optimizer learns
    coordinates β through it and plays R⁻¹β on these modes (`ModalBasis.amplitude_map`: orthogonal
    within each phase group); without it, the modes' own amplitudes."""
    job = {
        "protocol": PROTOCOL_VERSION,
        "caption": caption,
        "letter": letter,
        "outline": {"contours": contours, "fill_rule": "nonzero"},
        "transform": transform,
        "basis": {"modes": modes, "displacements": displacements,
                  **({"amplitude_map": amplitude_map} if amplitude_map is not None else {})},
        "parts": {"names": part_names, "point_parts": point_parts},
        "settings": merge_settings(settings),
    }
    validate_job(job)
    return job


def _finite_points(points, what: str) -> int:
    if not isinstance(points, list) or not points:
        raise ProtocolError(f"{what} must be a non-empty list of [x, y] points")
    for p in points:
        if not (isinstance(p, list) and len(p) == 2 and all(isinstance(v, (int, float)) and math.isfinite(v) for v in p)):
            raise ProtocolError(f"{what} holds a point that is not two finite numbers: {p!r}")
    return len(points)


def contour_sizes(contours, what: str = "outline") -> list[int]:
    if not isinstance(contours, list) or not contours:
        raise ProtocolError(f"{what} has no contours")
    sizes = []
    for k, c in enumerate(contours):
        n = _finite_points(c, f"{what} contour {k}")
        if n % 3 or n < 6:
            raise ProtocolError(f"{what} contour {k} has {n} control points; a closed cubic contour "
                                "has three per segment and at least two segments")
        sizes.append(n)
    return sizes


def validate_job(job: dict) -> None:
    if not isinstance(job, dict):
        raise ProtocolError("job.json must hold a JSON object")
    version = job.get("protocol")
    if not isinstance(version, int):
        raise ProtocolError("job.json has no protocol version; write it with sds_backend.protocol.new_job")
    if version > PROTOCOL_VERSION:
        raise ProtocolError(f"the job was written for protocol {version}, this backend speaks {PROTOCOL_VERSION}; "
                            "update the backend (Set Up Backend in Blender, or pip install the newer version)")
    for key in ("caption", "letter", "outline", "transform", "basis", "parts", "settings"):
        if key not in job:
            raise ProtocolError(f"job.json lacks {key!r}")
    if not isinstance(job["caption"], str) or not job["caption"].strip():
        raise ProtocolError("the caption is empty; describe the motion, e.g. 'a bird beating its wings'")
    n_points = sum(contour_sizes(job["outline"]["contours"]))
    modes, displacements = job["basis"]["modes"], job["basis"]["displacements"]
    if not modes or len(displacements) != len(modes):
        raise ProtocolError(f"the basis names {len(modes)} modes but holds {len(displacements)} displacement fields")
    for m, field in zip(modes, displacements):
        if _finite_points(field, f"mode {m.get('name')!r}") != n_points:
            raise ProtocolError(f"mode {m.get('name')!r} has {len(field)} displacements for {n_points} control points")
    _check_amplitude_map(job["basis"].get("amplitude_map"), len(modes))
    names = job["parts"]["names"]
    labels = job["parts"]["point_parts"]
    if len(labels) != n_points or any(not (0 <= label < len(names)) for label in labels):
        raise ProtocolError("parts.point_parts must give every control point a part index")
    for m in modes:
        if m.get("part") not in (*names, "whole"):
            raise ProtocolError(f"mode {m.get('name')!r} belongs to unknown part {m.get('part')!r}")
    _check_settings(job["settings"])


def _check_amplitude_map(matrix, n_modes: int) -> None:
    if matrix is None:
        return
    if not (isinstance(matrix, list) and len(matrix) == n_modes and all(
            isinstance(row, list) and len(row) == n_modes and
            all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v) for v in row)
            for row in matrix)):
        raise ProtocolError(f"basis.amplitude_map must be {n_modes} rows of {n_modes} finite numbers")
    if any(matrix[i][j] != 0 for i in range(n_modes) for j in range(i)) or \
            any(abs(matrix[i][i]) < 1e-9 for i in range(n_modes)):
        raise ProtocolError("basis.amplitude_map must be upper triangular with a non-zero diagonal "
                            "(ModalBasis.amplitude_map); recompute the modes")


def temporary_beside(path: Path, suffix: str = ".tmp") -> Path:
    """A fresh temporary path beside `path` for a write-then-rename: whatever lies there (a stale
    file, or a link planted to leave the job folder) is removed first, so nothing is written
    through a link; the rename then replaces `path` itself, link or file, never its target."""
    tmp = Path(path).with_name(Path(path).name + suffix)
    if tmp.is_symlink() or tmp.exists():
        tmp.unlink()
    return tmp


def open_fresh(path: Path, mode: str = "wb"):
    """Open a new file at `path` for writing, replacing whatever lies there (a link planted to leave
    the job folder included) instead of writing through it."""
    path = Path(path)
    if path.is_symlink() or path.exists():
        path.unlink()
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_BINARY", 0)
    return os.fdopen(os.open(path, flags, 0o644), mode)


def open_for_append(path: Path):
    """Open a job file to append to, replacing a link at its place by a file of its own."""
    path = Path(path)
    if path.is_symlink():
        path.unlink()
    return os.fdopen(os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0), 0o644), "a")


def inside_job_folder(path: Path) -> Path:
    """`path`, refused if it is a link that leads out of its job folder."""
    path = Path(path)
    if path.is_symlink() and Path(os.path.realpath(path)).parent != Path(os.path.realpath(path.parent)):
        raise ProtocolError(f"{str(path)!r} is a link out of its job folder; remove it (the backend reads and "
                            "writes only the folder's own files)")
    return path


def write_json_atomic(path: Path, data) -> None:
    """Write to a temporary file and rename: a reader never sees half a file."""
    path = Path(path)
    tmp = temporary_beside(path)
    tmp.write_text(json.dumps(data))
    os.replace(tmp, path)


def write_job(job_dir, job: dict) -> Path:
    validate_job(job)
    job_dir = Path(job_dir)
    job_dir.mkdir(parents=True, exist_ok=True)
    write_json_atomic(job_dir / JOB_FILE, job)
    return job_dir / JOB_FILE


def _read_json(path: Path, missing: str):
    inside_job_folder(path)
    if not path.is_file():
        raise ProtocolError(f"no {path.name} in {str(path.parent)!r}; {missing}")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ProtocolError(f"{path} is not valid JSON ({exc})") from exc


def read_job(job_dir) -> dict:
    job = _read_json(Path(job_dir) / JOB_FILE, "create the job folder first")
    validate_job(job)
    job["settings"] = merge_settings(job["settings"])
    return job


# -- results ----------------------------------------------------------------------------------
def validate_result(result: dict, job: dict) -> None:
    """Shapes, finite numbers and matching mode names, checked before anything touches a scene."""
    if not isinstance(result, dict) or result.get("protocol") != PROTOCOL_VERSION:
        raise ProtocolError("result.json is missing or from another protocol version")
    names = [m["name"] for m in job["basis"]["modes"]]
    if result.get("mode_names") != names:
        raise ProtocolError("result.json's modes do not match the job's; recompute modes and run again")
    s = job["settings"]
    amplitudes, phases = result.get("amplitudes"), result.get("phases")
    if not (isinstance(amplitudes, list) and len(amplitudes) == len(names)
            and all(isinstance(a, list) and len(a) == s["harmonics"] for a in amplitudes)):
        raise ProtocolError(f"result.json amplitudes must be {len(names)} × {s['harmonics']}")
    groups = result.get("phase_group")
    if not (isinstance(groups, list) and len(groups) == len(names) and isinstance(phases, list)
            and all(isinstance(g, int) and 0 <= g < len(phases) for g in groups)):
        raise ProtocolError("result.json phases and phase_group do not fit the modes")
    values = [v for a in amplitudes for v in a] + list(phases)
    if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values):
        raise ProtocolError("result.json holds non-finite amplitudes or phases")
    sizes = [len(c) for c in job["outline"]["contours"]]
    if contour_sizes(result.get("base_outline", []), "base outline") != sizes:
        raise ProtocolError("result.json's base outline does not share the job's contour structure")
    frames = result.get("frames")
    if not isinstance(frames, list) or len(frames) != s["frames"]:
        raise ProtocolError(f"result.json must hold {s['frames']} frames")
    for i, frame in enumerate(frames):
        if contour_sizes(frame, f"frame {i}") != sizes:
            raise ProtocolError(f"frame {i} does not share the job's contour structure")


def read_result(job_dir, job: dict) -> dict:
    result = _read_json(Path(job_dir) / RESULT_FILE, "the job has not finished")
    validate_result(result, job)
    return result


# -- events -----------------------------------------------------------------------------------
def format_event(event: str, **fields) -> str:
    if event not in EVENT_KINDS:
        raise ValueError(f"unknown event {event!r}")
    return json.dumps({"event": event, "protocol": PROTOCOL_VERSION, **fields})


def parse_event(line: str) -> dict | None:
    """One stdout line as an event, or None for anything else (a library's stray print)."""
    try:
        event = json.loads(line)
    except (json.JSONDecodeError, TypeError):
        return None
    return event if isinstance(event, dict) and event.get("event") in EVENT_KINDS else None
