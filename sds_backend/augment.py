"""One random perspective warp and resized crop, applied identically to every frame of a clip.

The video prior sees a clip, so the augmentation must not differ between frames (that would read
as motion); as in the anchors, a perspective distortion (p = 0.7, scale 0.5) and a resized crop
(70–100 % of the area), both drawn from the run's generator. Areas warped in from outside the
frame are filled with the background (white).
"""
from __future__ import annotations

import torch
import torch.nn.functional as F

PERSPECTIVE_PROBABILITY = 0.7
DISTORTION_SCALE = 0.5
CROP_SCALE = (0.7, 1.0)


def _homography(src: torch.Tensor, dst: torch.Tensor) -> torch.Tensor:
    """3 × 3 H with H·src ~ dst for four point pairs (normalized coordinates)."""
    rows = []
    for (x, y), (u, v) in zip(src.tolist(), dst.tolist()):
        rows.append([x, y, 1, 0, 0, 0, -u * x, -u * y])
        rows.append([0, 0, 0, x, y, 1, -v * x, -v * y])
    A = torch.tensor(rows, dtype=torch.float64)
    h = torch.linalg.solve(A, dst.reshape(-1).to(torch.float64))
    return torch.cat([h, torch.ones(1, dtype=torch.float64)]).reshape(3, 3)


def random_warp(generator: torch.Generator) -> torch.Tensor:
    """The output→input homography of one draw, in normalized [-1, 1] coordinates."""
    corners = torch.tensor([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]], dtype=torch.float64)
    draws = torch.rand(12, generator=generator, dtype=torch.float64)
    source = corners.clone()
    if draws[0] < PERSPECTIVE_PROBABILITY:
        source = corners - corners.sign() * draws[1:9].reshape(4, 2) * DISTORTION_SCALE
    area = CROP_SCALE[0] + (CROP_SCALE[1] - CROP_SCALE[0]) * draws[9]
    half = area.sqrt()
    centre = (draws[10:12] * 2 - 1) * (1 - half)
    source = centre + source * half  # the crop: the output shows this part of the (warped) input
    return _homography(corners, source)


def same_augmentation(frames: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
    """Warp `frames` `[F, 3, H, W]` (white background) by one random draw; differentiable in frames."""
    H = random_warp(generator).to(frames.device, torch.float32)
    _, _, h, w = frames.shape
    ys, xs = torch.meshgrid(torch.linspace(-1, 1, h, device=frames.device),
                            torch.linspace(-1, 1, w, device=frames.device), indexing="ij")
    points = torch.stack([xs, ys, torch.ones_like(xs)], dim=-1) @ H.T
    grid = (points[..., :2] / points[..., 2:3]).to(frames.dtype).expand(len(frames), h, w, 2)
    # sample the ink (1 − image) with zero padding, so what comes in from outside is background
    ink = F.grid_sample(1.0 - frames, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
    return 1.0 - ink
