"""Shape completion: the evidence bounds the shape, the trained prior fills what it leaves open.

The prior's latent is optimised (θ frozen) on the evidence:

loss = mean_c(|f(x_c)| + ||∇f(x_c) − n_c||) + E_x[(||∇f(x)|| − 1)²] + λ_z ||z||
       + λ_fs · mean_p max(0, −f(p))            (free-space points must lie outside)

with x_c the surface evidence (camera points, tactile patches) and p the free-space points
(gripper body, and space the camera saw empty). The shape's horizontal position is optimised
with z, since one view does not say where the object's centre is.

The mesh is then the zero level set of

    max(min(f, h), c, g, −z)

h: the signed distance of the solid the evidence supports (support.py: the hull of what was
seen and its table footprint, and a local hull around each contact); c: the camera's free-space
field (camera_space.py: outside the silhouette, or in front of the observed depth); g: the
gripper's free space (within `free_radius` of a point the hand occupied, but for the points
deeper than `hull_depth` inside the seen hull); −z: nothing below the table.
So the surface passes through what was observed, never enters what is known to be free, and
the prior decides only in the space the evidence leaves open.
"""

from __future__ import annotations

import contextlib
import dataclasses
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
import trimesh
from scipy.spatial import cKDTree
from torch.optim.adam import adam

from shapegrasp.services.completion.camera_space import CameraSpace
from shapegrasp.services.completion.model import load
from shapegrasp.services.completion.support import Support
from shapegrasp.services.completion.surface import Grid, closed_surface, coarse_to_fine

WEIGHTS = Path(__file__).resolve().parent / "weights" / "prior.pt"
COARSE_FACTOR = 4
"""The prior is first evaluated on every 4th grid node, then exactly near its surface."""


@contextlib.contextmanager
def flushed_denormals() -> Iterator[None]:
    """Denormal floats flushed to zero inside the block only.

    Tiny gradients make CPU steps many times slower; but the flag is process-wide and breaks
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
    steps: int = 30
    lr: float = 0.02
    offset_lr: float = 0.004
    surface_batch: int = 600
    free_batch: int = 500
    """points per step of each constraint: outside, inside the hull, the open space"""
    eikonal_batch: int = 300
    normal_weight: float = 0.3
    eikonal_weight: float = 0.1
    latent_weight: float = 0.01
    free_weight: float = 3.0
    pitch: float = 0.003
    """Marching-cubes grid spacing, m."""
    margin: float = 0.06
    """The mesh box reaches this far beyond the evidence, m."""
    camera_free_samples: int = 3000
    """Points of the box that the camera saw empty, drawn as free space for the latent fit."""
    free_radius: float = 0.002
    """Space within this distance of a free-space point is outside the shape, m (small: the
    hand's surface touches the object's where it grasped)."""
    open_samples: int = 1000
    """Points of the space no evidence decides (outside the hull, not seen empty)."""
    volume_weight: float = 1.0
    """Weight of the share of that space the prior fills, from points alone: of the shapes that
    explain the evidence, the smaller is the likelier (the hull is the smallest convex one)."""
    camera_volume_weight: float = 0.3
    """The same with a camera's free space, which already bounds the shape beside the object:
    there the weight mostly shortens the unseen back. Too high, it cuts the back short along
    the camera's axis; at 0, the shape bloats (`bench/completion.py --split validation`
    measures the completion on the views tuning may look at)."""
    volume_softness: float = 0.002
    """Width of the sigmoid that counts a point as filled, m."""
    hull_samples: int = 2000
    hull_depth: float = 0.003
    """Points this deep inside the hull of the evidence must be inside the prior's shape, m; the
    hand's free space bounds the shape only outside that depth of the seen hull. The hand is
    sampled on its skin: where it reached into the hull-filled opening of a cup, carving its
    skin out of the filled hull leaves hand-shaped slits, further from the cup than the hull."""
    skin_depth: float = 0.005
    """The solid reaches at least this far behind each point the camera saw, along its ray, m
    (support.py): more than the meshing grid's pitch, so that a thin wall seen from one side
    stays in the mesh."""
    touch_reach: float = 0.05
    """A group of contacts' local hull takes in the evidence this near them, m (support.py):
    about a hand's span, within which one convex part of the object closes around them."""


@dataclass
class Completion:
    mesh: trimesh.Trimesh
    latent: np.ndarray
    offset: np.ndarray
    warnings: list[str] = field(default_factory=list)
    timing: dict[str, float] = field(default_factory=dict)


class Completer:
    """The trained prior, loaded once; `complete` is safe to call repeatedly."""

    def __init__(
        self,
        weights: Path = WEIGHTS,
        device: str | None = None,
        config: InferenceConfig = InferenceConfig(),
    ) -> None:
        self.device = device or ("cuda" if torch.cuda.is_available() else "cpu")
        self.model, _, extra = load(weights, self.device)
        self.model.requires_grad_(False)
        self.prototypes = extra["prototypes"].to(self.device)
        self.config = config
        self._warm_up()

    def _warm_up(self) -> None:
        """A two-step, coarse completion of a small sphere as part of loading, so that the
        first request does not pay torch's one-time set-up of its kernels; it stays coarse
        because a full completion here would lengthen the start-up (`bench/startup.py`
        measures it)."""
        directions = np.random.default_rng(0).normal(size=(500, 3))
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        visible = directions[directions[:, 0] < 0.3]
        config, self.config = self.config, dataclasses.replace(self.config, steps=2, pitch=0.01)
        try:
            self.complete(0.04 * visible + [0.0, 0.0, 0.04], visible, np.zeros((0, 3)))
        finally:
            self.config = config

    def _tensor(self, array: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.asarray(array, np.float32), device=self.device)

    def field(self, latent: torch.Tensor, offset: torch.Tensor, points: torch.Tensor):
        """f at world points (N×3) for one latent and horizontal offset."""
        shift = torch.cat([offset, offset.new_zeros(1)])
        return self.model((points - shift)[None], latent[None])[0]

    def _start(
        self,
        surface: torch.Tensor,
        free: torch.Tensor,
        offset: torch.Tensor,
        generator: torch.Generator,
    ) -> torch.Tensor:
        """The prototype latent (or zero) that best explains a subsample of the evidence."""
        candidates = torch.cat(
            [self.prototypes, self.prototypes.new_zeros(1, self.model.config.latent_dim)]
        )
        pick = surface[torch.randperm(len(surface), generator=generator)[:256].to(self.device)]
        shift = torch.cat([offset, offset.new_zeros(1)])
        with torch.no_grad():
            on = self.model((pick - shift).expand(len(candidates), -1, -1), candidates)
            score = on.abs().mean(dim=1)
            if len(free):
                away = free[torch.randperm(len(free), generator=generator)[:256].to(self.device)]
                off = self.model((away - shift).expand(len(candidates), -1, -1), candidates)
                score = score + torch.relu(-off).mean(dim=1) * self.config.free_weight
        return candidates[int(torch.argmin(score))].clone()

    def complete(
        self,
        points: np.ndarray,
        normals: np.ndarray,
        free_space: np.ndarray,
        camera: CameraSpace | None = None,
        latent_init: np.ndarray | None = None,
        offset_init: np.ndarray | None = None,
        seed: int = 0,
        seen: np.ndarray | None = None,
        touched: np.ndarray | None = None,
        also_seen: np.ndarray | None = None,
        other_cameras: tuple[CameraSpace, ...] = (),
    ) -> Completion:
        """A watertight mesh explaining the evidence (all in one frame, table at z = 0).

        `seen` (default: all `points`) are what the camera saw, of which the shape's hull is
        made, with `also_seen`, what other views saw (the wrist camera's), whose free space
        `other_cameras` give; `touched`, where the hand felt the object
        (`complete.touched_support`: one point per contact, not a pad's whole patch, which
        lies flat against a curved surface), each of which bounds the shape with a local hull
        (support.py).
        """
        started = time.perf_counter()
        free_space = free_space.reshape(-1, 3)
        support = Support(
            points if seen is None else seen,
            np.zeros((0, 3)) if touched is None else touched,
            self.config.touch_reach,
            None if camera is None else camera.origin,
            self.config.skin_depth,
            also_seen,
        )
        cameras = [*([] if camera is None else [camera]), *other_cameras]
        bounds = Bounds(support, cameras, free_space, self.config)
        samples = bounds.samples(np.random.default_rng(seed))
        volume = self.config.volume_weight if camera is None else self.config.camera_volume_weight
        prepared = time.perf_counter()
        with flushed_denormals():
            latent, offset, warnings = self._fit(
                points, normals, samples, support.seen_hull, latent_init, offset_init, seed, volume
            )
            fitted = time.perf_counter()
            mesh = bounds.mesh(lambda p: self._prior(latent, offset, p))
        if len(mesh.faces) == 0 or not mesh.is_watertight:
            warnings.append("the prior gave no closed surface here; the convex hull stands in")
            mesh = support.seen_hull
        done = time.perf_counter()
        return Completion(
            mesh=mesh,
            latent=latent.cpu().numpy(),
            offset=offset.cpu().numpy(),
            warnings=warnings,
            timing={
                "total_s": done - started,
                "prepare_s": prepared - started,
                "optimise_s": fitted - prepared,
                "mesh_s": done - fitted,
            },
        )

    def _prior(self, latent: torch.Tensor, offset: torch.Tensor, points: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            values = [
                self.field(latent, offset, chunk)
                for chunk in torch.split(self._tensor(points), 65536)
            ]
        return torch.cat(values).cpu().numpy().astype(np.float64)

    def _fit(
        self,
        points: np.ndarray,
        normals: np.ndarray,
        samples: EvidenceSamples,
        hull: trimesh.Trimesh,
        latent_init: np.ndarray | None,
        offset_init: np.ndarray | None,
        seed: int,
        volume_weight: float,
    ) -> tuple[torch.Tensor, torch.Tensor, list[str]]:
        """(latent, horizontal offset, warnings) of the lowest loss seen; `volume_weight`: of
        the share of the open space the shape fills."""
        c = self.config
        generator = torch.Generator(device="cpu").manual_seed(seed)
        surface, surface_normals = self._tensor(points), self._tensor(normals)
        free, solid, unseen = (
            self._tensor(samples.free),
            self._tensor(samples.solid),
            self._tensor(samples.unseen),
        )
        low, high = self._tensor(samples.low), self._tensor(samples.high)
        start_offset = hull.centroid[:2] if offset_init is None else offset_init
        offset = self._tensor(start_offset).requires_grad_(True)
        latent = (
            self._start(surface, free, offset.detach(), generator)
            if latent_init is None
            else self._tensor(latent_init)
        ).requires_grad_(True)
        optimiser = FunctionalAdam([(latent, c.lr), (offset, c.offset_lr)])
        scale = self.model.config.scale

        def batch(points: torch.Tensor, size: int) -> torch.Tensor:
            return points[torch.randint(len(points), (size,), generator=generator)]

        best = (np.inf, latent.detach().clone(), offset.detach().clone())
        warnings: list[str] = []
        constraints = {"outside": free, "inside": solid, "open": unseen}
        if volume_weight == 0:
            del constraints["open"]
        constraints = {name: points for name, points in constraints.items() if len(points)}
        for _ in range(c.steps):
            rows = torch.randint(len(surface), (c.surface_batch,), generator=generator)
            box = low + (high - low) * torch.rand(c.eikonal_batch, 3, generator=generator)
            x = torch.cat([surface[rows], box]).requires_grad_(True)
            f = self.field(latent, offset, x)
            gradient = torch.autograd.grad(f.sum(), x, create_graph=True)[0]
            on, g = f[: c.surface_batch], gradient[c.surface_batch :]
            normal_error = (gradient[: c.surface_batch] - surface_normals[rows]).norm(dim=-1)
            loss = (
                on.abs().mean() / scale
                + c.normal_weight * normal_error.mean()
                + c.eikonal_weight * ((g.norm(dim=-1) - 1) ** 2).mean()
                + c.latent_weight * latent.norm()
            )
            if constraints:
                picked = torch.cat([batch(points, c.free_batch) for points in constraints.values()])
                split = self.field(latent, offset, picked).split(c.free_batch)
                values = dict(zip(constraints, split, strict=True))
                if "outside" in values:
                    loss = loss + c.free_weight * torch.relu(-values["outside"]).mean() / scale
                if "inside" in values:
                    loss = loss + c.free_weight * torch.relu(values["inside"]).mean() / scale
                if "open" in values:
                    filled = torch.sigmoid(-values["open"] / c.volume_softness).mean()
                    loss = loss + volume_weight * filled
            if not torch.isfinite(loss):
                warnings.append("the latent diverged; the best iterate before it is returned")
                break
            if loss.item() < best[0]:
                best = (loss.item(), latent.detach().clone(), offset.detach().clone())
            optimiser.step(loss)
        return best[1], best[2], warnings


class FunctionalAdam:
    """torch's Adam (default betas and eps) on a few tensors, each with its learning rate,
    through its functional form: `torch.optim.Adam` imports torch._dynamo when it is made,
    which costs more than a whole fit, in every process that completes."""

    def __init__(self, groups: list[tuple[torch.Tensor, float]]) -> None:
        self.groups = groups
        self.moments = [(torch.zeros_like(p), torch.zeros_like(p)) for p, _ in groups]
        self.steps = [torch.tensor(0.0) for _ in groups]

    def step(self, loss: torch.Tensor) -> None:
        """One step down the gradient of `loss`."""
        gradients = torch.autograd.grad(loss, [p for p, _ in self.groups])
        with torch.no_grad():
            for (p, lr), g, (m, v), step in zip(
                self.groups, gradients, self.moments, self.steps, strict=True
            ):
                adam(
                    [p], [g], [m], [v], [], [step],
                    foreach=None, capturable=False, differentiable=False, fused=None,
                    grad_scale=None, found_inf=None, has_complex=False, amsgrad=False,
                    beta1=0.9, beta2=0.999, lr=lr, weight_decay=0.0, eps=1e-8, maximize=False,
                )  # fmt: skip


@dataclass
class EvidenceSamples:
    """Points drawn once per completion for the latent fit, and the box they lie in."""

    low: np.ndarray
    high: np.ndarray
    free: np.ndarray
    """known to be outside: the hand's free space and space the camera saw empty"""
    solid: np.ndarray
    """deep inside the hull of the surface evidence"""
    unseen: np.ndarray
    """decided by no evidence: outside the hull, above the table, not known free"""


class Bounds:
    """What the evidence says about space: the solid it supports and the space it knows is
    free."""

    def __init__(
        self,
        support: Support,
        cameras: list[CameraSpace],
        free_space: np.ndarray,
        config: InferenceConfig,
    ) -> None:
        self.config = config
        self.support, self.cameras = support, cameras
        self.free_space = free_space[support.seen_distance(free_space) > -config.hull_depth]
        self.to_hull = support.distance
        self._hand = cKDTree(self.free_space) if len(self.free_space) else None
        self.low = support.low - config.margin
        self.high = support.high + config.margin
        self.low[2] = -1.5 * config.pitch  # the table (−z = 0) lies inside the grid, between nodes

    def known_free(self, points: np.ndarray) -> np.ndarray:
        """> 0 where the evidence says empty (m): below the table, seen empty, the hand's."""
        bounds = [-points[:, 2]]
        bounds += [camera.free(points) for camera in self.cameras]
        if self._hand is not None:
            bounds.append(self.config.free_radius - self._hand.query(points)[0])
        return np.max(bounds, axis=0)

    def samples(self, rng: np.random.Generator) -> EvidenceSamples:
        c = self.config
        box = rng.uniform(self.low, self.high, (4 * c.camera_free_samples, 3))
        seen_free = np.zeros((0, 3))
        if self.cameras:
            seen = np.max([camera.free(box) for camera in self.cameras], axis=0)
            seen_free = box[seen > 0][: c.camera_free_samples]
        within = rng.uniform(self.support.low, self.support.high, (4 * c.hull_samples, 3))
        box = rng.uniform(self.low, self.high, (4 * c.open_samples, 3))
        unseen = box[(self.to_hull(box) > 0) & (self.known_free(box) <= 0)]
        return EvidenceSamples(
            low=self.low,
            high=self.high,
            free=np.concatenate([self.free_space, seen_free]),
            solid=within[self.to_hull(within) < -c.hull_depth][: c.hull_samples],
            unseen=unseen[: c.open_samples],
        )

    def mesh(self, prior: Callable[[np.ndarray], np.ndarray]) -> trimesh.Trimesh:
        """The zero level set of max(min(prior, hull), known free), on a grid cropped to the
        space the evidence does not know to be free; the prior is evaluated only where it
        decides (outside the hull, not known free)."""
        c = self.config
        band = c.pitch * np.sqrt(3)
        grid = Grid.covering(self.low, self.high, c.pitch, COARSE_FACTOR)
        coarse = grid.every(COARSE_FACTOR)
        maybe = np.argwhere(
            self.known_free(coarse.points()).reshape(coarse.shape) < COARSE_FACTOR * band
        )
        if len(maybe) == 0:
            return trimesh.Trimesh()
        grid = grid.cropped(
            (maybe.min(axis=0) - 1) * COARSE_FACTOR, (maybe.max(axis=0) + 1) * COARSE_FACTOR
        )
        nodes = grid.points()
        free_bound = self.known_free(nodes)
        near = free_bound < band
        hull_bound = np.full(len(nodes), np.inf)
        hull_bound[near] = self.to_hull(nodes[near])
        free_bound, hull_bound = free_bound.reshape(grid.shape), hull_bound.reshape(grid.shape)
        decides = (free_bound < band) & (hull_bound > -band)
        values = coarse_to_fine(prior, grid, decides, COARSE_FACTOR)
        return closed_surface(np.maximum(np.minimum(values, hull_bound), free_bound), grid)
