"""The optimization (paper §3.3–§4): the drive's amplitudes and phases under the video prior from
the first step, the shape network joining at `motion_only_steps`; never per-vertex trajectories.

Every random draw (initial drive, timesteps, noise, augmentation) comes from one CPU generator
whose state is checkpointed with the parameters and optimizer moments, so a resumed CPU run is
bit-for-bit the uninterrupted one.
"""
from __future__ import annotations

import math

import numpy as np
import torch

from modal_core.drive.hold import hold_of
from modal_core.geometry.outline import CANVAS_SIZE, Outline

from . import anchors
from .geometry import harmonic_coefficients, once_coefficients, segment_index, split_contours, turned_frames
from .priors import VideoPrior
from .protocol import PROTOCOL_VERSION, contour_sizes
from .raster import composite, coverage
from .schedules import motion_learning_rate, shape_learning_rate
from .shape import ShapeNetwork

INITIAL_AMPLITUDE_STD = 1.0  # px: small, so the first frames are the letter, yet phases get gradient


class ModalOptimization:
    def __init__(self, job: dict, prior: VideoPrior):
        s = self.settings = job["settings"]
        self.job, self.prior = job, prior
        self.generator = torch.Generator().manual_seed(s["seed"])
        self.sizes = contour_sizes(job["outline"]["contours"])
        self.index, self.topology = segment_index(self.sizes)
        self.source = torch.tensor([p for c in job["outline"]["contours"] for p in c], dtype=torch.float32)
        self.basis = torch.tensor(job["basis"]["displacements"], dtype=torch.float32)  # [M, Q, 2]
        parts = job["parts"]["names"]
        self.phase_names = [*parts, "whole"]
        self.phase_group = torch.tensor([self.phase_names.index(m["part"]) for m in job["basis"]["modes"]])
        self.times = torch.arange(s["frames"], dtype=torch.float32) / s["frames"]
        n_modes = len(self.basis)

        # The optimizer's amplitudes are coordinates β through the job's map (ModalBasis.amplitude_map:
        # orthogonal within each phase group); the modes play R⁻¹β.
        self.amplitude_map = torch.tensor(job["basis"].get("amplitude_map", np.eye(n_modes).tolist()),
                                          dtype=torch.float32)
        # Held parts: the modes play P·R⁻¹β, P the projection that keeps their cores still (the same
        # one Blender plays the result through), so no step can move them.
        hold = hold_of(np.moveaxis(np.asarray(job["basis"]["displacements"], float), 0, 2),
                       job["basis"]["hold_core"], s["hold"]) if s["hold"] else None
        self.hold_projection = None if hold is None else \
            torch.tensor(hold.projection(self.phase_group.numpy()), dtype=torch.float32)
        self.turned = [m for m, rate in enumerate(job["basis"].get("turn_rates", [])) if s["turns"] and rate]
        if self.turned:
            parts = job["parts"]["names"]
            spins = s["spins"] or [0] * len(parts)
            modes = job["basis"]["modes"]
            self.turn_rates = torch.tensor([job["basis"]["turn_rates"][m] for m in self.turned], dtype=torch.float32)
            self.turn_spins = torch.tensor([spins[parts.index(modes[m]["part"])] for m in self.turned],
                                           dtype=torch.float32)
        g = self.generator
        # the initial drive is drawn for the modes themselves, so the first frames are the letter
        initial = torch.randn(n_modes, s["harmonics"], generator=g) * INITIAL_AMPLITUDE_STD
        self.coordinates = (self.amplitude_map @ initial).requires_grad_()
        self.phases = (torch.rand(len(self.phase_names), generator=g) * 2 * math.pi).requires_grad_()
        # a once-drive's non-returning component: the pose each mode ends in (α px), learned like the
        # amplitudes and held still like them (the pose is one time function for every mode)
        self.end = torch.zeros(n_modes).requires_grad_() if s["drive"] == "once" else None
        self.end_projection = None if hold is None or self.end is None else \
            torch.tensor(hold.projection(np.zeros(n_modes, int)), dtype=torch.float32)
        self.free_table = None
        if s["free_drive"]:  # ablation: one free coefficient per frame and mode
            self.free_table = (torch.randn(s["frames"], n_modes, generator=g) * INITIAL_AMPLITUDE_STD).requires_grad_()
        torch.manual_seed(s["seed"])  # the shape network's initial weights
        self.shape = ShapeNetwork(CANVAS_SIZE)  # points live on the layout's canvas whatever the raster's size
        lr = s["learning_rates"]
        motion = [{"params": [self.free_table], "name": "amplitude"}] if self.free_table is not None else \
            [{"params": [self.coordinates] + ([self.end] if self.end is not None else []), "name": "amplitude"},
             {"params": [self.phases], "name": "phase"}]
        self.motion_optimizer = torch.optim.Adam(motion, lr=lr["amplitude"])
        self.shape_optimizer = torch.optim.Adam(self.shape.parameters(), lr=lr["shape"])
        self.step = 0

        source_np = self.source.numpy().astype(float)
        segments = source_np[self.index.numpy()]
        bounds = np.cumsum([0, *self.topology.contour_lengths])
        ink = Outline([segments[a:b] for a, b in zip(bounds[:-1], bounds[1:])]).flatten(8)
        self.triangles = torch.as_tensor(anchors.inside_triangles(source_np, ink))
        self.source_angles = anchors.triangle_angles(self.source, self.triangles).detach()
        self.joint_edges = torch.as_tensor(anchors.joint_edges(np.asarray(job["parts"]["point_parts"]), self.sizes))
        with torch.no_grad():
            self.source_coverage = self.coverage(self.source[None])[0]

    # -- the model ---------------------------------------------------------------------------
    @property
    def shape_active(self) -> bool:
        return not self.settings["frozen_shape"] and self.step >= self.settings["motion_only_steps"]

    @property
    def amplitudes(self) -> torch.Tensor:
        """The modes' own amplitudes (n_modes, H), R⁻¹β, with the held parts projected still."""
        amplitudes = torch.linalg.solve_triangular(self.amplitude_map, self.coordinates, upper=True)
        return amplitudes if self.hold_projection is None else self.hold_projection @ amplitudes

    def set_amplitudes(self, amplitudes) -> None:
        with torch.no_grad():
            self.coordinates.copy_(self.amplitude_map @ torch.as_tensor(amplitudes, dtype=torch.float32))

    @property
    def end_pose(self) -> torch.Tensor | None:
        """A once-drive's end pose (n_modes,) α px, the held parts projected still; None for a loop."""
        if self.end is None or self.end_projection is None:
            return self.end
        return self.end_projection @ self.end

    def coefficients(self) -> torch.Tensor:
        if self.free_table is not None:
            return self.free_table
        s = self.settings
        periodic = harmonic_coefficients(self.amplitudes, self.phases, self.phase_group, self.times, s["a_max"],
                                         s["speed"])
        return periodic if self.end is None else once_coefficients(periodic, self.end_pose, s["frames"])

    def base_points(self) -> torch.Tensor:
        """The sculpted base; exactly the source while sculpting is off (or frozen)."""
        return self.source + self.shape(self.source) if self.shape_active else self.source

    def frame_points(self, base: torch.Tensor) -> torch.Tensor:
        alpha = self.coefficients()
        if not self.turned:
            return base[None] + torch.einsum("fm,mqd->fqd", alpha, self.basis)
        return base[None] + turned_frames(alpha, self.basis, self.turned, self.turn_rates, self.turn_spins, self.times)

    def coverage(self, points: torch.Tensor) -> torch.Tensor:
        """Ink of the frames on a canvas of `settings.canvas` px: the letter's layout (CANVAS_SIZE px)
        rasterized at that size."""
        size = self.settings["canvas"]
        return coverage(points[:, self.index] * (size / CANVAS_SIZE), self.topology, size, size)

    # -- one step ----------------------------------------------------------------------------
    def _set_learning_rates(self):
        s, lr = self.settings, self.settings["learning_rates"]
        for group in self.motion_optimizer.param_groups:
            group["lr"] = motion_learning_rate(self.step, lr[group["name"]], lr["motion_warmup"], s["steps"],
                                               lr["motion_final_fraction"])
        shape_lr = shape_learning_rate(self.step, s["motion_only_steps"], lr["shape"], lr["shape_final"],
                                       lr["shape_warmup"], s["steps"])
        for group in self.shape_optimizer.param_groups:
            group["lr"] = shape_lr

    def losses(self) -> dict[str, torch.Tensor]:
        w = self.settings["loss_weights"]
        base = self.base_points()
        frames = self.frame_points(base)
        rgb = composite(self.coverage(frames))
        terms = {"sds": w["sds"] * self.prior.loss(rgb, self.step, self.generator),
                 "edge": w["edge"] * anchors.edge_stretch(frames, base, self.joint_edges)}
        if self.shape_active:
            terms["perceptual"] = w["perceptual"] * anchors.perceptual_distance(self.coverage(base[None])[0],
                                                                                self.source_coverage)
            terms["conformal"] = w["conformal"] * anchors.conformal_distance(base, self.triangles, self.source_angles)
        return terms

    def take_step(self) -> dict[str, float]:
        """One optimizer step; returns the loss terms (NaN ones included: the caller stops)."""
        self._set_learning_rates()
        self.motion_optimizer.zero_grad(set_to_none=True)
        self.shape_optimizer.zero_grad(set_to_none=True)
        terms = self.losses()
        total = sum(terms.values())
        values = {k: v.item() for k, v in terms.items()} | {"total": total.item()}
        if not math.isfinite(values["total"]):
            return values
        total.backward()
        self.motion_optimizer.step()
        if self.shape_active:
            self.shape_optimizer.step()
        self.step += 1
        return values

    # -- checkpoints and results -------------------------------------------------------------
    def state_dict(self) -> dict:
        return {"protocol": PROTOCOL_VERSION, "step": self.step, "coordinates": self.coordinates.detach().clone(),
                "phases": self.phases.detach().clone(),
                "free_table": None if self.free_table is None else self.free_table.detach().clone(),
                "end": None if self.end is None else self.end.detach().clone(),
                "shape": self.shape.state_dict(), "motion_optimizer": self.motion_optimizer.state_dict(),
                "shape_optimizer": self.shape_optimizer.state_dict(), "generator": self.generator.get_state()}

    def load_state_dict(self, state: dict) -> None:
        with torch.no_grad():
            self.coordinates.copy_(state["coordinates"])
            self.phases.copy_(state["phases"])
            if self.free_table is not None:
                self.free_table.copy_(state["free_table"])
            if self.end is not None:
                self.end.copy_(state["end"])
        self.shape.load_state_dict(state["shape"])
        self.motion_optimizer.load_state_dict(state["motion_optimizer"])
        self.shape_optimizer.load_state_dict(state["shape_optimizer"])
        self.generator.set_state(state["generator"])
        self.step = int(state["step"])

    @torch.no_grad()
    def current_frames(self) -> tuple[torch.Tensor, torch.Tensor]:
        base = self.base_points()
        return base, self.frame_points(base)

    @torch.no_grad()
    def result(self) -> dict:
        base, frames = self.current_frames()
        s = self.settings
        return {
            "protocol": PROTOCOL_VERSION,
            "caption": self.job["caption"],
            "letter": self.job["letter"],
            "mode_names": [m["name"] for m in self.job["basis"]["modes"]],
            "amplitudes": self.amplitudes.tolist(),
            "phases": [float(p) for p in torch.remainder(self.phases, 2 * math.pi)],
            "phase_names": self.phase_names,
            "phase_group": self.phase_group.tolist(),
            "free_table": None if self.free_table is None else self.free_table.tolist(),
            "drive": s["drive"], "end": None if self.end is None else self.end_pose.tolist(),
            "a_max": s["a_max"], "speed": s["speed"], "harmonics": s["harmonics"],
            "base_outline": split_contours(base.numpy(), self.sizes),
            "frames": [split_contours(f, self.sizes) for f in frames.numpy()],
            "transform": self.job["transform"],
            "steps_done": self.step,
            "settings": s,
        }
