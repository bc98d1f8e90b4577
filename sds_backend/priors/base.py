"""What every video prior shares: the interface the optimization calls, the loading error, the
checks on a model folder, and the SDS loss whose gradient is a given latent-space direction."""
from __future__ import annotations

import gc
from pathlib import Path

import torch
import torch.nn.functional as F


class PriorError(RuntimeError):
    """The prior cannot be loaded; the message says where to get the weights and how to point at them."""


class VideoPrior:
    """Scores frames `[F, 3, H, W]` in [0, 1]; `loss` returns a scalar whose gradient is the signal."""

    resolution: int

    def loss(self, frames: torch.Tensor, step: int, generator: torch.Generator) -> torch.Tensor:
        raise NotImplementedError


def looks_like_path(model: str) -> bool:
    return model.startswith((".", "/", "~")) or "\\" in model or Path(model).expanduser().exists() \
        or model.count("/") != 1


def model_source(model: str, weights_help: str) -> str:
    """`model` as diffusers reads it: a local folder (which must hold a pipeline's model_index.json,
    as `save_pretrained` writes it) or a hub id."""
    if not looks_like_path(model):
        return model
    folder = Path(model).expanduser()
    if not (folder / "model_index.json").is_file():
        raise PriorError(f"model folder {str(folder)!r} not found or not a diffusers pipeline "
                         f"(no model_index.json); {weights_help}")
    return str(folder)


def load_error(source: str, allow_download: bool, exc: Exception, weights_help: str) -> PriorError:
    hint = "" if allow_download else " (downloads are off: allow them, or use a local folder)"
    return PriorError(f"could not load {source!r}{hint}: {str(exc).splitlines()[0]}; {weights_help}")


def frozen(*modules, device: torch.device | None = None) -> None:
    """The prior's networks as the paper keeps them: no gradients into their weights, evaluation
    mode (no dropout), and on `device` when one is given."""
    for module in modules:
        module.requires_grad_(False).eval()
        if device is not None:
            module.to(device)


def quiet_libraries() -> None:
    """Library progress bars and notices would interleave with our event stream."""
    import diffusers
    import transformers
    for library in (diffusers, transformers):
        library.utils.logging.set_verbosity_error()
        library.utils.logging.disable_progress_bar()


def release_memory(device: torch.device) -> None:
    """Give the freed text encoder's memory back (to the GPU's driver where there is one)."""
    gc.collect()
    if device.type == "cuda":
        torch.cuda.empty_cache()
    elif device.type == "mps":
        torch.mps.empty_cache()


def sds_loss(latents: torch.Tensor, grad: torch.Tensor) -> torch.Tensor:
    """A scalar whose gradient with respect to `latents` is exactly `grad` (held constant)."""
    target = (latents.float() - grad.float()).detach()
    return 0.5 * F.mse_loss(latents.float(), target, reduction="sum")


def narrowed(configs: dict[str, dict], width_keys: dict[str, tuple], width_divisor: int) -> dict[str, dict]:
    """`configs` with each entry named in `width_keys` divided by `width_divisor` (lists element-wise):
    the same architecture, narrower, for runs on a CPU."""
    for name, keys in width_keys.items():
        for key in keys:
            value = configs[name][key]
            values = value if isinstance(value, list) else [value]
            if any(v % width_divisor for v in values):
                raise ValueError(f"width_divisor {width_divisor} does not divide {name} {key} {value}")
            narrow = [v // width_divisor for v in values]
            configs[name][key] = narrow if isinstance(value, list) else narrow[0]
    return configs
