"""Temporal consistency and the X-CLIP concept score: optional, and skipped with a note here.

Both are image-model scores taken from the baselines: temporal consistency (after AniClipart) is
the mean cosine similarity of consecutive frames' CLIP image features, and Concept (after Dynamic
Typography) is the X-CLIP score between the clip and its caption. They need model weights and
torch. modal_core never imports torch and never downloads anything, so this module only looks for
the weights in local folders and says what it found; a number for either score has to come from
an interpreter that has torch (the backend's).
"""
from __future__ import annotations

import os
from dataclasses import asdict, dataclass
from pathlib import Path


@dataclass(frozen=True)
class ImageModel:
    score: str  # the metric it serves
    hub_id: str
    env_var: str  # a local folder holding the weights, if set


IMAGE_MODELS = (
    ImageModel("temporal_consistency", "openai/clip-vit-base-patch32", "MODAL_CLIP_WEIGHTS"),
    ImageModel("concept", "microsoft/xclip-base-patch32", "MODAL_XCLIP_WEIGHTS"),
)


@dataclass(frozen=True)
class OptionalScore:
    name: str
    value: float | None
    note: str

    def to_dict(self) -> dict:
        return asdict(self)


def hub_cache() -> Path:
    if os.environ.get("HF_HUB_CACHE"):
        return Path(os.environ["HF_HUB_CACHE"])
    return Path(os.environ.get("HF_HOME", Path.home() / ".cache" / "huggingface")) / "hub"


def local_weights(model: ImageModel) -> tuple[Path | None, str]:
    """The folder holding the model's config, and where it was looked for (for the note).

    The environment variable, when set, is the only place looked; otherwise the local hub cache.
    """
    if os.environ.get(model.env_var):
        folder = Path(os.environ[model.env_var])
        return (folder if (folder / "config.json").is_file() else None), f"{model.env_var}={folder}"
    snapshots = hub_cache() / ("models--" + model.hub_id.replace("/", "--")) / "snapshots"
    found = sorted(snapshots.glob("*/config.json")) if snapshots.is_dir() else []
    return (found[-1].parent if found else None), f"{hub_cache()} (or set {model.env_var} to a folder)"


def optional_scores() -> list[OptionalScore]:
    scores = []
    for model in IMAGE_MODELS:
        folder, looked = local_weights(model)
        if folder is None:
            note = f"skipped: no local weights for {model.hub_id} in {looked}; nothing is downloaded"
        else:
            note = (f"skipped: weights found at {folder}, but this score runs an image model on torch, "
                    "which modal_core never imports; score the clip in the backend's interpreter")
        scores.append(OptionalScore(model.score, None, note))
    return scores
