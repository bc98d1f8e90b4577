"""Wan 2.1 T2V 1.3B (`Wan-AI/Wan2.1-T2V-1.3B-Diffusers`, Apache-2.0: commercial use allowed), read
through diffusers (`WanTransformer3DModel`, `AutoencoderKLWan`, the UMT5 text encoder) from a local
folder laid out as `WanPipeline.save_pretrained` writes it (offline unless the job allows download),
and its score distillation.

Wan is a flow-matching model: on the straight path x_t = (1 − t)·x₀ + t·ε (t = σ in [0, 1]) it
predicts the velocity v = dx_t/dt = ε − x₀. Its denoised estimate is x̂₀ = x_t − t·v̂, and the
noise it implies is ε̂ = x_t + (1 − t)·v̂. Substituting x_t:

    x₀ − x̂₀ = t·(v̂ − (ε − x₀))          ε̂ − ε = (1 − t)·(v̂ − (ε − x₀))

so both SDS forms (DreamFusion's ε̂ − ε, and the x₀-space pull toward the model's denoised
estimate) are the velocity residual v̂ − (ε − x₀) times a weight w(t). This is the rectified-flow
SDS gradient of Yang et al., "Text-to-Image Rectified Flow as Plug-and-Play Priors" (RFDS, ICLR
2025, arXiv:2406.03293), ∇ = E[w(t)·(v̂(x_t, y, t) − (ε − x₀))·∂x₀/∂θ], with classifier-free guidance
v̂ = v̂_∅ + g·(v̂_y − v̂_∅) as in their CFG variant and in `WanPipeline`. We take w(t) = t, which
makes the gradient exactly x₀ − x̂₀: for a model that knows the clip should be y (x̂₀ = y for every
x_t) it is x₀ − y at every t, the gradient of ½‖x₀ − y‖² (tests/sds_backend/test_wan.py checks that
sign and scale on such an analytic velocity field). As on the ModelScope path, the gradient is
applied to the VAE latents of our rendered frames and flows back through the VAE encoder, the
rasterizer and the drive to the modal parameters.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import torch
import torch.nn.functional as F
from torch.utils.checkpoint import checkpoint

from ..augment import same_augmentation
from .base import (PriorError, VideoPrior, frozen, load_error, model_source, narrowed, quiet_libraries,
                   release_memory, sds_loss)

# Wan's own figures (README "Priors" cites each): 480P, 81 frames (4k + 1: the VAE keeps the first frame
# and compresses each later 4 into one latent frame), guidance 5.0 (the model card's example), the 1000
# training timesteps of its flow-matching scheduler, whose flow_shift (3.0) we read from the folder.
DEFAULTS = {"resolution": 480, "frames": 81, "guidance_scale": 5.0, "timestep_range": (50, 949)}
MAX_TEXT_TOKENS = 512  # WanPipeline's max_sequence_length
TEMPORAL_STRIDE = 4  # AutoencoderKLWan encodes frame 0, then frames in groups of 4
SCHEDULERS = ("UniPCMultistepScheduler", "FlowMatchEulerDiscreteScheduler")  # what Wan's folders name
WEIGHTS_HELP = ("download the Wan 2.1 weights once (for example `huggingface-cli download "
                "Wan-AI/Wan2.1-T2V-1.3B-Diffusers --local-dir ~/models/Wan2.1-T2V-1.3B-Diffusers`, about 28 GB "
                "in float32, most of it the UMT5 text encoder, which is freed after the caption) and set "
                "prior.model to that folder (in Blender: Preferences → Wan Model Folder)")
CONFIGS_DIR = Path(__file__).resolve().parents[1] / "configs" / "wan"
# widths: dividing all by one number keeps the blocks, the per-head width, the patch and the latent size
# (and the text encoder's vocabulary: random weights read through our tokenizer use a hundred ids)
WIDTH_KEYS = {"transformer": ("num_attention_heads", "ffn_dim", "text_dim"),
              "text_encoder": ("d_model", "d_ff", "num_heads", "vocab_size"),
              "vae": ("base_dim",)}


@dataclass
class WanComponents:
    tokenizer: object
    text_encoder: torch.nn.Module
    vae: torch.nn.Module
    transformer: torch.nn.Module
    flow_shift: float
    train_timesteps: int


def _schedule(config: dict) -> tuple[float, int]:
    """(flow shift, training timesteps) from a scheduler config Wan's folders ship."""
    if config.get("_class_name") not in SCHEDULERS:
        raise PriorError(f"the Wan folder's scheduler is {config.get('_class_name')!r}, not one of "
                         f"{', '.join(SCHEDULERS)}; {WEIGHTS_HELP}")
    shift = config.get("flow_shift", config.get("shift"))
    return float(shift if shift is not None else 1.0), int(config.get("num_train_timesteps", 1000))


def load_components(model: str, allow_download: bool, device: torch.device, dtype: torch.dtype) -> WanComponents:
    """Each component by its subfolder, as `WanPipeline.save_pretrained` lays them out."""
    from diffusers import AutoencoderKLWan, UniPCMultistepScheduler, WanTransformer3DModel
    from transformers import AutoTokenizer, UMT5EncoderModel

    quiet_libraries()
    source = model_source(model, WEIGHTS_HELP)
    options = {"local_files_only": not allow_download}
    try:
        tokenizer = AutoTokenizer.from_pretrained(source, subfolder="tokenizer", **options)
        text_encoder = UMT5EncoderModel.from_pretrained(source, subfolder="text_encoder", dtype=dtype, **options)
        vae = AutoencoderKLWan.from_pretrained(source, subfolder="vae", torch_dtype=dtype, **options)
        transformer = WanTransformer3DModel.from_pretrained(source, subfolder="transformer", torch_dtype=dtype,
                                                            **options)
        # the config alone (either scheduler Wan ships): SDS needs only its shift and timestep count
        scheduler_config = UniPCMultistepScheduler.load_config(source, subfolder="scheduler", **options)
    except (OSError, ValueError) as exc:
        raise load_error(source, allow_download, exc, WEIGHTS_HELP) from exc
    frozen(text_encoder, vae, transformer, device=device)
    return WanComponents(tokenizer, text_encoder, vae, transformer, *_schedule(scheduler_config))


class WanPrior(VideoPrior):
    """Flow-matching score distillation (one pass per step) with classifier-free guidance: see the
    module's docstring for the gradient and where it comes from."""

    def __init__(self, components: WanComponents, caption: str, *, guidance_scale: float,
                 timestep_range: tuple[int, int], resolution: int | None):
        self.vae, self.transformer = components.vae, components.transformer
        self.device, self.dtype = self.transformer.device, self.transformer.dtype
        self.guidance_scale = guidance_scale
        self.timestep_range = timestep_range
        self.flow_shift, self.train_timesteps = components.flow_shift, components.train_timesteps
        self.resolution = resolution or DEFAULTS["resolution"]
        config = self.vae.config
        shape = (1, config.z_dim, 1, 1, 1)
        self.latents_mean = torch.tensor(config.latents_mean, dtype=torch.float32).view(shape).to(self.device)
        self.latents_std = torch.tensor(config.latents_std, dtype=torch.float32).view(shape).to(self.device)
        self.text_embeddings = self._encode(components, caption)
        components.text_encoder = components.tokenizer = None  # free the text encoder: only used once
        release_memory(self.device)

    @torch.no_grad()
    def _encode(self, components: WanComponents, caption: str) -> torch.Tensor:
        """[2, L, D]: the caption, then the empty (unconditional) one; past each one's tokens zeros,
        as `WanPipeline` feeds them."""
        tokenizer = components.tokenizer
        length = min(MAX_TEXT_TOKENS, tokenizer.model_max_length)
        tokens = tokenizer([caption, ""], padding="max_length", max_length=length, truncation=True,
                           add_special_tokens=True, return_attention_mask=True, return_tensors="pt")
        mask = tokens.attention_mask.to(self.device)
        hidden = components.text_encoder(tokens.input_ids.to(self.device), mask).last_hidden_state
        return (hidden * mask[..., None]).to(self.dtype)

    def to_time(self, step: torch.Tensor) -> torch.Tensor:
        """A training timestep (0 … N−1) as the flow time t = σ in (0, 1), shifted as Wan's scheduler
        shifts it: σ = s·u / (1 + (s − 1)·u), u = step / N."""
        u = step.float() / self.train_timesteps
        return self.flow_shift * u / (1 + (self.flow_shift - 1) * u)

    def encode_frames(self, frames: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """Normalized VAE latents `[1, C, F', h, w]` of frames `[F, 3, H, W]` in [0, 1]. The clip is
        lengthened to 4k + 1 frames by repeating its last (the VAE drops frames past the last whole
        group of 4); the encoder pass is checkpointed to bound activation memory."""
        extra = (-(len(frames) - 1)) % TEMPORAL_STRIDE
        frames = torch.cat([frames, frames[-1:].expand(extra, -1, -1, -1)]) if extra else frames
        video = (frames * 2.0 - 1.0).to(self.dtype).permute(1, 0, 2, 3).unsqueeze(0)  # [1, 3, F, H, W]
        encode = lambda x: self.vae.encode(x).latent_dist.parameters  # noqa: E731
        params = checkpoint(encode, video, use_reentrant=False) if video.requires_grad else encode(video)
        mean, logvar = params.float().chunk(2, dim=1)
        std = torch.exp(0.5 * logvar.clamp(-30.0, 20.0))
        eps = torch.randn(mean.shape, generator=generator, dtype=torch.float32)  # a sample, as the anchors do
        return (mean + std * eps.to(mean.device) - self.latents_mean) / self.latents_std

    def velocity(self, noisy: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """The guided velocity v̂ = v̂_∅ + g·(v̂_y − v̂_∅) at `noisy` (float32), one batched pass."""
        timestep = (t * self.train_timesteps).to(self.device, torch.float32).expand(2)
        pred = self.transformer(torch.cat([noisy, noisy]).to(self.dtype), timestep,
                                encoder_hidden_states=self.text_embeddings).sample.float()
        text, uncond = pred.chunk(2)
        return uncond + self.guidance_scale * (text - uncond)

    def loss(self, frames: torch.Tensor, step: int, generator: torch.Generator) -> torch.Tensor:
        frames = same_augmentation(F.interpolate(frames, size=(self.resolution,) * 2, mode="bilinear",
                                                 antialias=True, align_corners=False), generator)
        return self.sds(self.encode_frames(frames, generator), generator)

    def sds(self, latents: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """A scalar whose gradient with respect to `latents` is t·(v̂ − (ε − x₀)) = x₀ − x̂₀."""
        lo, hi = self.timestep_range
        # one time per clip, fresh noise everywhere; all drawn on the CPU generator so a CPU run
        # resumes bit-for-bit and a GPU run is seeded the same way
        t = self.to_time(torch.randint(lo, hi + 1, (1,), generator=generator)).to(self.device)
        noise = torch.randn(latents.shape, generator=generator, dtype=torch.float32).to(self.device)
        with torch.no_grad():
            clean = latents.detach().float()
            v = self.velocity((1 - t) * clean + t * noise, t)
            grad = torch.nan_to_num(t * (v - (noise - clean)))  # w(t) = t: x₀ − x̂₀
        return sds_loss(latents, grad)


Prior = WanPrior  # the family's prior, as the registry (priors/__init__.py) builds it


# -- pipelines written for tests and benchmarks ----------------------------------------------
def wan_configs(width_divisor: int = 1) -> dict[str, dict]:
    """Wan 2.1 T2V 1.3B's transformer, VAE, UMT5 text-encoder and scheduler configs as shipped in
    `configs/wan/` (see configs/README.md), each width divided by `width_divisor`."""
    configs = {name: json.loads((CONFIGS_DIR / f"{name}.json").read_text())
               for name in ("transformer", "vae", "text_encoder", "scheduler")}
    return narrowed(configs, WIDTH_KEYS, width_divisor)


def _tokenizer(max_length: int):
    """A T5 (Unigram) tokenizer over single characters: the real one's class, a vocabulary of our own."""
    from transformers import T5Tokenizer

    pieces = [("<pad>", 0.0), ("</s>", 0.0), ("<unk>", 0.0), ("▁", -2.0)]
    pieces += [(chr(c), -3.0) for c in range(ord("!"), ord("~") + 1)]
    return T5Tokenizer(vocab=pieces, extra_ids=0, model_max_length=max_length)


def random_full_components(device: torch.device, dtype: torch.dtype, width_divisor: int = 1) -> WanComponents:
    """Wan 2.1 T2V 1.3B's architecture with random weights, for time and memory benchmarks and tests,
    built from the shipped configs by `from_config` (as `from_pretrained` builds the real models)
    directly on `device` (the meta device included: shapes and parameter counts without memory)."""
    from diffusers import AutoencoderKLWan, WanTransformer3DModel
    from transformers import UMT5Config, UMT5EncoderModel

    quiet_libraries()
    configs = wan_configs(width_divisor)
    torch.manual_seed(0)
    with torch.device(device):
        transformer = WanTransformer3DModel.from_config(configs["transformer"]).to(dtype)
        vae = AutoencoderKLWan.from_config(configs["vae"]).to(dtype)
        text_encoder = UMT5EncoderModel(UMT5Config.from_dict(configs["text_encoder"])).to(dtype)
    frozen(text_encoder, vae, transformer)
    return WanComponents(_tokenizer(MAX_TEXT_TOKENS), text_encoder, vae, transformer, *_schedule(configs["scheduler"]))


def write_tiny_pipeline(folder) -> Path:
    """A randomly initialised, tiny Wan pipeline saved exactly as the real one is laid out: the
    released architecture's block structure (3 spatial and 2 temporal VAE halvings, patch 1×2×2),
    every width a few channels."""
    from diffusers import AutoencoderKLWan, WanTransformer3DModel
    from transformers import UMT5Config, UMT5EncoderModel

    quiet_libraries()
    torch.manual_seed(0)
    tokenizer = _tokenizer(16)
    text_encoder = UMT5EncoderModel(UMT5Config(vocab_size=len(tokenizer), d_model=16, d_kv=8, d_ff=32, num_layers=2,
                                               num_heads=2, relative_attention_num_buckets=8,
                                               relative_attention_max_distance=16, pad_token_id=0, eos_token_id=1))
    transformer = WanTransformer3DModel(patch_size=(1, 2, 2), num_attention_heads=2, attention_head_dim=12,
                                        in_channels=4, out_channels=4, text_dim=16, freq_dim=16, ffn_dim=32,
                                        num_layers=2, rope_max_seq_len=64)
    vae = AutoencoderKLWan(base_dim=4, z_dim=4, dim_mult=[1, 1, 1, 1], num_res_blocks=1,
                           temperal_downsample=[False, True, True],
                           latents_mean=[0.1, -0.2, 0.0, 0.3], latents_std=[1.5, 0.8, 1.0, 2.0])
    schedule = _schedule(wan_configs()["scheduler"])
    return save_pipeline(WanComponents(tokenizer, text_encoder, vae, transformer, *schedule), folder)


def save_pipeline(components: WanComponents, folder) -> Path:
    """`components` saved as the released pipeline is laid out, for `load_components` to read back."""
    from diffusers import UniPCMultistepScheduler, WanPipeline

    scheduler = UniPCMultistepScheduler(prediction_type="flow_prediction", use_flow_sigmas=True,
                                        flow_shift=components.flow_shift,
                                        num_train_timesteps=components.train_timesteps)
    WanPipeline(tokenizer=components.tokenizer, text_encoder=components.text_encoder, vae=components.vae,
                transformer=components.transformer, scheduler=scheduler).save_pretrained(folder)
    return Path(folder)
