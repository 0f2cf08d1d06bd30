"""Shape completion with the trained prior: optimise the latent (θ frozen) on the evidence.

loss = mean_c(|f(x_c)| + ||∇f(x_c) − n_c||) + E_x[(||∇f(x)|| − 1)²] + λ_z ||z||
       + λ_fs · mean_p max(0, −f(p))            (free-space points must lie outside)

with x_c the surface evidence (camera points, tactile patches) and p the free-space points
(gripper body, camera silhouette). The shape's horizontal position is optimised with z, since
one view does not say where the object's centre is. The mesh is the zero level set of
max(f, −z): nothing below the table.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import trimesh

from shapegrasp.services.completion.baselines import convex_hull
from shapegrasp.services.completion.model import load
from shapegrasp.services.completion.surface import extract

WEIGHTS = Path(__file__).resolve().parent / "weights" / "prior.pt"


@contextlib.contextmanager
def flushed_denormals() -> Iterator[None]:
    """Denormal floats flushed to zero inside the block only.

    Tiny gradients make CPU steps ten times slower; but the flag is process-wide and breaks
    other numeric code (scipy's cKDTree recurses forever on points near z = 0), so it is
    switched off again on the way out.
    """
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(False)


@dataclass(frozen=True)
class InferenceConfig:
    steps: int = 60
    lr: float = 0.02
    offset_lr: float = 0.004
    surface_batch: int = 1000
    free_batch: int = 1000
    eikonal_batch: int = 400
    normal_weight: float = 0.3
    eikonal_weight: float = 0.1
    latent_weight: float = 0.01
    free_weight: float = 3.0
    pitch: float = 0.004
    """Marching-cubes grid spacing, m."""
    margin: float = 0.06
    """The mesh box reaches this far beyond the evidence, m."""


@dataclass
class Completion:
    mesh: trimesh.Trimesh
    latent: np.ndarray
    offset: np.ndarray
    warnings: list[str] = field(default_factory=list)
    timing: dict[str, float] = field(default_factory=dict)


class Completer:
    """The trained prior, loaded once; `complete` is safe to call repeatedly."""

    def __init__(self, weights: Path = WEIGHTS, device: str | None = None,
                 config: InferenceConfig = InferenceConfig()) -> None:  # fmt: skip
        self.device = device or ("cuda" if torch.cuda.is_available() else "cpu")
        self.model, _, extra = load(weights, self.device)
        self.model.requires_grad_(False)
        self.prototypes = extra["prototypes"].to(self.device)
        self.config = config

    def warm_up(self) -> None:
        """One completion of a small sphere, so that the first request does not pay torch's
        one-time set-up (about 2 s on CPU)."""
        directions = np.random.default_rng(0).normal(size=(500, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        visible = directions[directions[:, 0] < 0.3]
        self.complete(0.04 * visible + [0.0, 0.0, 0.04], visible, np.zeros((0, 3)))

    def _tensor(self, array: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.asarray(array, np.float32), device=self.device)

    def field(self, latent: torch.Tensor, offset: torch.Tensor, points: torch.Tensor):
        """f at world points (N×3) for one latent and horizontal offset."""
        shift = torch.cat([offset, offset.new_zeros(1)])
        return self.model((points - shift)[None], latent[None])[0]

    def _start(self, surface: torch.Tensor, free: torch.Tensor, offset: torch.Tensor,
               ) -> torch.Tensor:  # fmt: skip
        """The prototype latent (or zero) that best explains a subsample of the evidence."""
        candidates = torch.cat(
            [self.prototypes, self.prototypes.new_zeros(1, self.model.config.latent_dim)]
        )
        pick = surface[torch.randperm(len(surface), device=self.device)[:256]]
        shift = torch.cat([offset, offset.new_zeros(1)])
        with torch.no_grad():
            on = self.model((pick - shift).expand(len(candidates), -1, -1), candidates)
            score = on.abs().mean(dim=1)
            if len(free):
                away = free[torch.randperm(len(free), device=self.device)[:256]]
                off = self.model((away - shift).expand(len(candidates), -1, -1), candidates)
                score = score + torch.relu(-off).mean(dim=1) * self.config.free_weight
        return candidates[int(torch.argmin(score))].clone()

    def complete(self, points: np.ndarray, normals: np.ndarray, free_space: np.ndarray,
                 latent_init: np.ndarray | None = None, offset_init: np.ndarray | None = None,
                 seed: int = 0) -> Completion:  # fmt: skip
        """A watertight mesh explaining the evidence (all in one frame, table at z = 0)."""
        with flushed_denormals():
            return self._complete(points, normals, free_space, latent_init, offset_init, seed)

    def _complete(self, points, normals, free_space, latent_init, offset_init, seed) -> Completion:
        c, started = self.config, time.perf_counter()
        generator = torch.Generator(device="cpu").manual_seed(seed)
        surface, surface_normals = self._tensor(points), self._tensor(normals)
        free = self._tensor(free_space.reshape(-1, 3))
        hull = convex_hull(points)
        low = torch.as_tensor(hull.bounds[0] - c.margin, dtype=torch.float32, device=self.device)
        high = torch.as_tensor(hull.bounds[1] + c.margin, dtype=torch.float32, device=self.device)
        low[2] = -2 * c.pitch  # the table's cut max(f, −z) lies inside the grid, not on its face
        start_offset = hull.centroid[:2] if offset_init is None else offset_init
        offset = self._tensor(start_offset).requires_grad_(True)
        latent = (self._start(surface, free, offset.detach()) if latent_init is None
                  else self._tensor(latent_init)).requires_grad_(True)  # fmt: skip
        optimiser = torch.optim.Adam([
            {"params": [latent], "lr": c.lr}, {"params": [offset], "lr": c.offset_lr},
        ])  # fmt: skip
        scale = self.model.config.scale
        best = (np.inf, latent.detach().clone(), offset.detach().clone())
        warnings: list[str] = []
        prepared = time.perf_counter()
        for _ in range(c.steps):
            rows = torch.randint(len(surface), (c.surface_batch,), generator=generator)
            x = surface[rows].clone().requires_grad_(True)
            f = self.field(latent, offset, x)
            gradient = torch.autograd.grad(f.sum(), x, create_graph=True)[0]
            box = low + (high - low) * torch.rand(c.eikonal_batch, 3, generator=generator)
            box.requires_grad_(True)
            g = torch.autograd.grad(self.field(latent, offset, box).sum(), box,
                                    create_graph=True)[0]  # fmt: skip
            loss = (f.abs().mean() / scale
                    + c.normal_weight * (gradient - surface_normals[rows]).norm(dim=-1).mean()
                    + c.eikonal_weight * ((g.norm(dim=-1) - 1) ** 2).mean()
                    + c.latent_weight * latent.norm())  # fmt: skip
            if len(free):
                away = free[torch.randint(len(free), (c.free_batch,), generator=generator)]
                loss = (
                    loss
                    + c.free_weight * torch.relu(-self.field(latent, offset, away)).mean() / scale
                )
            if not torch.isfinite(loss):
                warnings.append("the latent diverged; the best iterate before it is returned")
                break
            if loss.item() < best[0]:
                best = (loss.item(), latent.detach().clone(), offset.detach().clone())
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
        optimised = time.perf_counter()
        _, latent_best, offset_best = best

        def sdf(p: np.ndarray) -> np.ndarray:
            with torch.no_grad():
                values = torch.cat([
                    self.field(latent_best, offset_best, chunk)
                    for chunk in torch.split(self._tensor(p), 65536)
                ])  # fmt: skip
            return np.maximum(values.cpu().numpy().astype(np.float64), -p[:, 2])

        mesh = extract(sdf, low.cpu().numpy(), high.cpu().numpy(), c.pitch)
        if len(mesh.faces) == 0 or not mesh.is_watertight:
            warnings.append("the prior gave no closed surface here; the convex hull stands in")
            mesh = hull
        done = time.perf_counter()
        return Completion(
            mesh=mesh,
            latent=latent_best.cpu().numpy(),
            offset=offset_best.cpu().numpy(),
            warnings=warnings,
            timing={"total_s": done - started, "prepare_s": prepared - started,
                    "optimise_s": optimised - prepared, "mesh_s": done - optimised},
        )  # fmt: skip
