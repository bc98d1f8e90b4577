"""ModelScope `text-to-video-ms-1.7b` (the paper's prior, licensed CC-BY-NC-4.0: non-commercial use
only), read through diffusers from a local folder or a hub id (offline unless the job allows
download), and its video score distillation. Only its tokenizer, text encoder (freed once the
caption is encoded), VAE and UNet are used. The same loader reads the tiny random pipeline the
tests write with `save_pretrained`, so tests exercise the real code path.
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

# The paper's figures (§4): 256 px (the UNet's sample size 32 × the VAE's 8), 16 frames, guidance 30,
# timesteps 50 to 949 of the 1000 it was trained on.
DEFAULTS = {"resolution": 256, "frames": 16, "guidance_scale": 30.0, "timestep_range": (50, 949)}
VAE_CHUNK = 4  # frames per VAE-encoder pass; each chunk is checkpointed to bound activation memory
WEIGHTS_HELP = ("download the ModelScope weights once (for example `huggingface-cli download "
                "ali-vilab/text-to-video-ms-1.7b --local-dir ~/models/text-to-video-ms-1.7b`, about 7 GB in "
                "fp16) and set prior.model to that folder (in Blender: Preferences → Model folder)")


@dataclass
class DiffusionComponents:
    tokenizer: object
    text_encoder: torch.nn.Module
    vae: torch.nn.Module
    unet: torch.nn.Module
    scheduler: object


def load_components(model: str, allow_download: bool, device: torch.device, dtype: torch.dtype) -> DiffusionComponents:
    """Each component by its subfolder, as `TextToVideoSDPipeline.save_pretrained` lays them out."""
    from diffusers import AutoencoderKL, DDIMScheduler, UNet3DConditionModel
    from transformers import CLIPTextModel, CLIPTokenizer

    quiet_libraries()
    source = model_source(model, WEIGHTS_HELP)
    options = {"local_files_only": not allow_download}
    try:
        tokenizer = CLIPTokenizer.from_pretrained(source, subfolder="tokenizer", **options)
        text_encoder = CLIPTextModel.from_pretrained(source, subfolder="text_encoder", dtype=dtype, **options)
        vae = AutoencoderKL.from_pretrained(source, subfolder="vae", torch_dtype=dtype, low_cpu_mem_usage=False,
                                            **options)
        unet = UNet3DConditionModel.from_pretrained(source, subfolder="unet", torch_dtype=dtype,
                                                    low_cpu_mem_usage=False, **options)
        scheduler = DDIMScheduler.from_pretrained(source, subfolder="scheduler", **options)
    except (OSError, ValueError) as exc:
        raise load_error(source, allow_download, exc, WEIGHTS_HELP) from exc
    frozen(text_encoder, vae, unet, device=device)
    return DiffusionComponents(tokenizer, text_encoder, vae, unet, scheduler)


class DiffusionPrior(VideoPrior):
    """Video score distillation (one SDS pass per step) with classifier-free guidance."""

    def __init__(self, components: DiffusionComponents, caption: str, *, guidance_scale: float,
                 timestep_range: tuple[int, int], resolution: int | None):
        self.vae, self.unet, self.scheduler = components.vae, components.unet, components.scheduler
        self.device, self.dtype = self.unet.device, self.unet.dtype
        self.guidance_scale = guidance_scale
        self.timestep_range = timestep_range
        self.resolution = resolution or model_resolution(self.unet.config, self.vae.config)
        self.scaling_factor = self.vae.config.scaling_factor
        # float32 before the move: MPS has no float64
        self.alphas_cumprod = self.scheduler.alphas_cumprod.float().to(self.device)
        self.text_embeddings = self._encode(components, caption)
        components.text_encoder = components.tokenizer = None  # free the text encoder: only used once
        release_memory(self.device)

    @torch.no_grad()
    def _encode(self, components: DiffusionComponents, caption: str) -> torch.Tensor:
        tokens = components.tokenizer([caption, ""], padding="max_length", truncation=True,
                                      max_length=components.tokenizer.model_max_length, return_tensors="pt")
        hidden = components.text_encoder(tokens.input_ids.to(self.device))[0]
        return hidden.to(self.dtype)  # [2, L, D]: text, unconditional

    def _encode_frames(self, frames: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """VAE latents `[1, C, F, h, w]`, the encoder run in checkpointed chunks of frames."""
        pixels = (frames * 2.0 - 1.0).to(self.dtype)
        latents = []
        for start in range(0, len(pixels), VAE_CHUNK):
            chunk = pixels[start:start + VAE_CHUNK]
            dist_params = checkpoint(lambda x: self.vae.encode(x).latent_dist.parameters, chunk, use_reentrant=False) \
                if chunk.requires_grad else self.vae.encode(chunk).latent_dist.parameters
            mean, logvar = dist_params.chunk(2, dim=1)
            std = torch.exp(0.5 * logvar.clamp(-30.0, 20.0))
            eps = torch.randn(mean.shape, generator=generator, dtype=torch.float32)  # a sample, as the anchors do
            latents.append(mean + std * eps.to(mean.device, mean.dtype))
        return (torch.cat(latents) * self.scaling_factor).permute(1, 0, 2, 3).unsqueeze(0)

    def loss(self, frames: torch.Tensor, step: int, generator: torch.Generator) -> torch.Tensor:
        frames = same_augmentation(F.interpolate(frames, size=(self.resolution,) * 2, mode="bilinear",
                                                 antialias=True, align_corners=False), generator)
        latents = self._encode_frames(frames, generator)
        lo, hi = self.timestep_range
        # one timestep per clip, fresh noise per frame; all drawn on the CPU generator so a CPU run
        # resumes bit-for-bit and a GPU run is seeded the same way
        t = torch.randint(lo, hi + 1, (1,), generator=generator)
        noise = torch.randn(latents.shape, generator=generator, dtype=torch.float32).to(self.device, latents.dtype)
        alpha_bar = self.alphas_cumprod[t.to(self.device)].to(latents.dtype)
        with torch.no_grad():
            noisy = alpha_bar.sqrt() * latents + (1 - alpha_bar).sqrt() * noise
            pred = self.unet(torch.cat([noisy, noisy]), t.to(self.device).expand(2),
                             encoder_hidden_states=self.text_embeddings).sample
            text, uncond = pred.chunk(2)
            eps = uncond + self.guidance_scale * (text - uncond)
            grad = torch.nan_to_num((1 - alpha_bar) * (eps - noise)).float()
        return sds_loss(latents, grad)


# -- pipelines written for tests and benchmarks ----------------------------------------------
def _byte_vocabulary() -> dict[str, int]:
    """CLIP's byte-level alphabet, each symbol alone and word-final, plus the two specials."""
    printable = [*range(ord("!"), ord("~") + 1), *range(ord("¡"), ord("¬") + 1), *range(ord("®"), ord("ÿ") + 1)]
    extra = [b for b in range(256) if b not in printable]
    symbols = [chr(b) for b in printable] + [chr(256 + i) for i in range(len(extra))]
    vocab = {"<|startoftext|>": 0, "<|endoftext|>": 1}
    for s in symbols + [s + "</w>" for s in symbols]:
        vocab[s] = len(vocab)
    return vocab


def write_tiny_pipeline(folder) -> Path:
    """A randomly initialised, tiny text-to-video pipeline saved exactly as the real one is laid out."""
    from diffusers import AutoencoderKL, DDIMScheduler, UNet3DConditionModel
    from transformers import CLIPTextConfig, CLIPTextModel, CLIPTokenizer

    quiet_libraries()
    torch.manual_seed(0)
    vocab = _byte_vocabulary()
    tokenizer = CLIPTokenizer(vocab=vocab, merges=[], model_max_length=16)
    text_encoder = CLIPTextModel(CLIPTextConfig(vocab_size=len(vocab), hidden_size=16, intermediate_size=32,
                                                num_attention_heads=2, num_hidden_layers=2, max_position_embeddings=16,
                                                bos_token_id=0, eos_token_id=1, pad_token_id=1, projection_dim=16))
    unet = UNet3DConditionModel(block_out_channels=(8, 16), layers_per_block=1, sample_size=16, in_channels=4,
                                out_channels=4, down_block_types=("CrossAttnDownBlock3D", "DownBlock3D"),
                                up_block_types=("UpBlock3D", "CrossAttnUpBlock3D"), cross_attention_dim=16,
                                attention_head_dim=4, norm_num_groups=4)
    vae = AutoencoderKL(block_out_channels=(8, 8), in_channels=3, out_channels=3, latent_channels=4,
                        down_block_types=["DownEncoderBlock2D"] * 2, up_block_types=["UpDecoderBlock2D"] * 2,
                        sample_size=32, norm_num_groups=4)
    scheduler = DDIMScheduler(beta_start=0.00085, beta_end=0.012, beta_schedule="scaled_linear",
                              clip_sample=False, set_alpha_to_one=False)
    return save_pipeline(DiffusionComponents(tokenizer, text_encoder, vae, unet, scheduler), folder)


def save_pipeline(components: DiffusionComponents, folder) -> Path:
    """`components` saved as the released pipeline is laid out, for `load_components` to read back."""
    from diffusers import TextToVideoSDPipeline

    pipe = TextToVideoSDPipeline(vae=components.vae, text_encoder=components.text_encoder,
                                 tokenizer=components.tokenizer, unet=components.unet, scheduler=components.scheduler)
    pipe.save_pretrained(folder)
    return Path(folder)


CONFIGS_DIR = Path(__file__).resolve().parents[1] / "configs"
# The config entries that are widths (channels, heads, norm groups): dividing all of them by one number
# keeps every block, the sample size and the per-head width, and so the resolution and latent size.
WIDTH_KEYS = {"unet": ("block_out_channels", "cross_attention_dim", "attention_head_dim", "norm_num_groups"),
              "vae": ("block_out_channels", "norm_num_groups"),
              "text_encoder": ("hidden_size", "intermediate_size", "num_attention_heads", "projection_dim")}


def modelscope_configs(width_divisor: int = 1) -> dict[str, dict]:
    """ModelScope 1.7b's UNet, VAE and text-encoder configs as shipped in `configs/` (see its README),
    each width divided by `width_divisor`: the same architecture, narrower, for runs on a CPU."""
    configs = {name: json.loads((CONFIGS_DIR / f"{name}.json").read_text()) for name in WIDTH_KEYS}
    return narrowed(configs, WIDTH_KEYS, width_divisor)


def model_resolution(unet_config, vae_config) -> int:
    """The model's own frame size in pixels: the UNet's latent sample size times the VAE's downscale."""
    if unet_config.sample_size is None:
        raise PriorError("the UNet config has no sample_size, so the model's resolution is unknown; "
                         "set model_resolution in the job")
    return unet_config.sample_size * 2 ** (len(vae_config.block_out_channels) - 1)


def random_full_components(device: torch.device, dtype: torch.dtype, width_divisor: int = 1) -> DiffusionComponents:
    """ModelScope 1.7b's architecture with random weights, for time and memory benchmarks and tests.

    Built from the shipped configs by `from_config`, as `from_pretrained` builds the real models, directly
    on `device` (the meta device included: shapes and parameter counts without memory).
    """
    from diffusers import AutoencoderKL, DDIMScheduler, UNet3DConditionModel
    from transformers import CLIPTextConfig, CLIPTextModel, CLIPTokenizer

    quiet_libraries()
    configs = modelscope_configs(width_divisor)
    torch.manual_seed(0)
    with torch.device(device):
        unet = UNet3DConditionModel.from_config(configs["unet"]).to(dtype)
        vae = AutoencoderKL.from_config(configs["vae"]).to(dtype)
        text_encoder = CLIPTextModel(CLIPTextConfig.from_dict(configs["text_encoder"])).to(dtype)
    tokenizer = CLIPTokenizer(vocab=_byte_vocabulary(), merges=[],
                              model_max_length=configs["text_encoder"]["max_position_embeddings"])
    scheduler = DDIMScheduler(beta_start=0.00085, beta_end=0.012, beta_schedule="scaled_linear",
                              clip_sample=False, set_alpha_to_one=False)
    frozen(text_encoder, vae, unet)
    return DiffusionComponents(tokenizer, text_encoder, vae, unet, scheduler)


Prior = DiffusionPrior  # the family's prior, as the registry (priors/__init__.py) builds it
