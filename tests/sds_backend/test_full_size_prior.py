"""The full-size prior (`random_full`, ModelScope 1.7b's architecture): built from the shipped configs on
the meta device (parameter counts, resolution, caption embedding; no memory), and the same architecture
at 1/16 width through a real SDS step on the CPU."""
import pytest
import torch

from sds_backend import priors
from sds_backend.priors import DiffusionPrior, random_full_components

CAPTION = "a letter kicking a ball"


def make_prior(components) -> DiffusionPrior:
    return DiffusionPrior(components, CAPTION, guidance_scale=30.0, timestep_range=(50, 949), resolution=None)


def test_the_full_size_prior_is_modelscope_at_256_px():
    """Before its sample size came from ModelScope's config, this crashed: `None * 8` (a TypeError)."""
    components = random_full_components(torch.device("meta"), torch.float16)
    millions = {name: sum(p.numel() for p in getattr(components, name).parameters()) / 1e6
                for name in ("unet", "vae", "text_encoder")}
    assert millions["unet"] == pytest.approx(1411.2, abs=0.1)
    assert millions["vae"] == pytest.approx(83.65, abs=0.01)  # Stable Diffusion 1.x's VAE
    assert millions["text_encoder"] == pytest.approx(340.4, abs=0.1)  # OpenCLIP ViT-H's text tower, 23 layers
    prior = make_prior(components)
    assert prior.resolution == 256 and prior.unet.config.sample_size == 32
    assert prior.dtype == torch.float16 and prior.text_embeddings.shape == (2, 77, 1024)


def test_narrowing_keeps_blocks_sample_size_and_head_width():
    full, narrow = priors.modelscope_configs(), priors.modelscope_configs(width_divisor=8)
    assert narrow["unet"]["block_out_channels"] == [40, 80, 160, 160]
    for name in ("unet", "vae"):
        assert narrow[name]["down_block_types"] == full[name]["down_block_types"]
        assert narrow[name]["layers_per_block"] == full[name]["layers_per_block"]
    assert narrow["unet"]["sample_size"] == 32
    # diffusers reads the UNet's attention_head_dim as its number of heads, so channels per head stay
    assert narrow["unet"]["block_out_channels"][0] // narrow["unet"]["attention_head_dim"] == \
        full["unet"]["block_out_channels"][0] // full["unet"]["attention_head_dim"]
    with pytest.raises(ValueError, match="does not divide"):
        priors.modelscope_configs(width_divisor=3)


def test_the_narrowed_architecture_takes_an_sds_step():
    """One SDS loss through the VAE and UNet at ModelScope's latent size, and its gradient to the pixels."""
    prior = make_prior(random_full_components(torch.device("cpu"), torch.float32, width_divisor=16))
    assert prior.resolution == 256
    shapes = {}
    prior.unet.register_forward_hook(
        lambda unet, args, output: shapes.update(noisy=tuple(args[0].shape), noise_pred=tuple(output.sample.shape)))
    frames = torch.rand(2, 3, 64, 64, generator=torch.Generator().manual_seed(0)).requires_grad_(True)

    loss = prior.loss(frames, step=0, generator=torch.Generator().manual_seed(1))
    loss.backward()
    # [text and unconditional, latent channels, frames, 32, 32]: the frames at 256 px, 8 × smaller
    assert shapes == {"noisy": (2, 4, 2, 32, 32), "noise_pred": (2, 4, 2, 32, 32)}
    assert loss.ndim == 0 and torch.isfinite(loss) and loss > 0
    assert torch.isfinite(frames.grad).all() and frames.grad.abs().sum() > 0
