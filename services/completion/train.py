"""Train the shape prior (auto-decoder): `shapegrasp train-completion`.

Data are made on the first run and kept in the work folder; training checkpoints there every
`checkpoint_every` steps and resumes from the last checkpoint when started again. The result,
with the command and seed that produced it, is written to `--out` (the shipped weights are
`services/completion/weights/prior.pt`).
"""

from __future__ import annotations

import json
import shlex
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from scipy.cluster.vq import kmeans2
from tqdm import tqdm

from shapegrasp.services.completion import dataset
from shapegrasp.services.completion.infer import flushed_denormals
from shapegrasp.services.completion.model import PriorConfig, ShapePrior, save

SHIPPED = Path(__file__).resolve().parent / "weights" / "prior.pt"
PROTOTYPES = 48
"""Latents kept as starting points for inference (k-means centres of the training latents)."""


@dataclass(frozen=True)
class TrainConfig:
    steps: int = 2_000
    """length of the cosine learning-rate schedule, all of it trained"""
    procedural: int = 480
    urdfs: int = 240
    household_copies: int = 8
    """instances of each household train object (resting poses, yaws and scales)"""
    seed: int = 7
    shapes_per_step: int = 16
    surface_per_shape: int = 384
    space_per_shape: int = 768
    lr: float = 5e-4
    latent_lr: float = 1e-3
    clamp: float = 0.03
    """SDF targets beyond ±clamp metres are clamped (DeepSDF)."""
    normal_weight: float = 0.3
    eikonal_weight: float = 0.1
    latent_weight: float = 1e-4
    latent_bound: float = 1.0
    """training latents are kept inside this ball (DeepSDF's code bound): unbounded, they grow
    until the softplus units saturate and f goes constant"""
    checkpoint_every: int = 500


def _data(work: Path, config: TrainConfig) -> dict[str, np.ndarray]:
    c = config
    path = work / f"data-{c.procedural}-{c.urdfs}-{c.household_copies}-{c.seed}.npz"
    if not path.is_file():
        work.mkdir(parents=True, exist_ok=True)
        found = dataset.training_set(c.procedural, c.urdfs, c.seed, c.household_copies)
        arrays = dataset.stack(found)
        np.savez(path, **arrays)
    return dict(np.load(path))


def loss_terms(
    model: ShapePrior,
    latents: torch.Tensor,
    surface: torch.Tensor,
    normals: torch.Tensor,
    points: torch.Tensor,
    sdf: torch.Tensor,
    config: TrainConfig,
) -> dict[str, torch.Tensor]:
    """The training loss by term; distances in units of the model's input scale."""
    scale = model.config.scale
    surface, points = surface.requires_grad_(True), points.requires_grad_(True)
    on_surface, in_space = model(surface, latents), model(points, latents)
    grad_surface = torch.autograd.grad(on_surface.sum(), surface, create_graph=True)[0]
    grad_space = torch.autograd.grad(in_space.sum(), points, create_graph=True)[0]
    c = config.clamp
    return {
        "surface": (on_surface.abs() / scale).mean(),
        "sdf": ((in_space.clamp(-c, c) - sdf.clamp(-c, c)).abs() / scale).mean(),
        "normal": config.normal_weight * (grad_surface - normals).norm(dim=-1).mean(),
        "eikonal": config.eikonal_weight * ((grad_space.norm(dim=-1) - 1) ** 2).mean(),
        "latent": config.latent_weight * (latents**2).sum(dim=-1).mean(),
    }


def health(model: ShapePrior, latents: torch.Tensor, points: torch.Tensor) -> dict[str, float]:
    """What shows a dying network: the latents' mean norm, how much f still varies over
    space (near 0: f went constant) and the share of hidden units that are off everywhere."""
    with torch.no_grad():
        values, pre = model.layer_inputs(points, latents)
        off = [(p < 0).flatten(0, 1).all(dim=0).float().mean() for p in pre]
    return {
        "latent_norm": float(latents.norm(dim=-1).mean()),
        "f_std_m": float(values.std(dim=1).mean()),
        "dead_units": float(torch.stack(off).mean()),
    }


def train(
    work: Path,
    out: Path,
    config: TrainConfig,
    prior: PriorConfig | None = None,
    device: str = "cpu",
) -> Path:
    """Train (or resume) and write the weights to `out`."""
    with flushed_denormals():
        return _train(work, out, config, prior or PriorConfig(), device)


def _train(work: Path, out: Path, config: TrainConfig, prior: PriorConfig, device: str) -> Path:
    torch.manual_seed(config.seed)
    data = {
        k: torch.from_numpy(v).to(device) for k, v in _data(work, config).items() if k != "names"
    }
    count = data["surface"].shape[0]
    model = ShapePrior(prior).to(device)
    latents = torch.nn.Parameter(torch.randn(count, prior.latent_dim, device=device) * 0.01)
    optimiser = torch.optim.Adam(
        [
            {"params": model.parameters(), "lr": config.lr},
            {"params": [latents], "lr": config.latent_lr},
        ]
    )
    schedule = torch.optim.lr_scheduler.CosineAnnealingLR(optimiser, config.steps, 0.05)
    checkpoint, start, spent, loss = work / "checkpoint.pt", 0, 0.0, torch.tensor(float("nan"))
    if checkpoint.is_file():
        state = torch.load(checkpoint, map_location=device, weights_only=False)
        model.load_state_dict(state["model"])
        latents.data.copy_(state["latents"])
        optimiser.load_state_dict(state["optimiser"])
        schedule.load_state_dict(state["schedule"])
        start, spent, loss = state["step"], state["seconds"], torch.tensor(state["loss"])
    generator = torch.Generator(device="cpu").manual_seed(config.seed + start)
    began = time.perf_counter() - spent
    last = config.steps
    history: list[dict] = state["history"] if checkpoint.is_file() else []
    bar = tqdm(range(start, last), desc="training", unit="step", initial=start, total=last)
    for step in bar:
        shapes = torch.randint(count, (config.shapes_per_step,), generator=generator)
        s = torch.randint(
            data["surface"].shape[1], (config.surface_per_shape,), generator=generator
        )
        q = torch.randint(data["points"].shape[1], (config.space_per_shape,), generator=generator)
        rows = shapes[:, None]
        terms = loss_terms(
            model,
            latents[shapes],
            data["surface"][rows, s],
            data["normals"][rows, s],
            data["points"][rows, q],
            data["sdf"][rows, q],
            config,
        )
        loss = sum(terms.values())
        optimiser.zero_grad()
        loss.backward()
        optimiser.step()
        schedule.step()
        with torch.no_grad():
            norms = latents.data.norm(dim=-1, keepdim=True)
            latents.data.mul_((config.latent_bound / norms).clamp(max=1.0))
        if step % 50 == 0:
            bar.set_postfix({k: f"{v.item():.4f}" for k, v in terms.items()})
        if (step + 1) % config.checkpoint_every == 0 or step + 1 == last:
            probe = data["points"][:64, :: data["points"].shape[1] // 512]
            history.append(
                {"step": step + 1, "loss": loss.item()}
                | health(model, latents[:64].detach(), probe)
            )
            torch.save(
                {
                    "model": model.state_dict(),
                    "latents": latents.detach(),
                    "optimiser": optimiser.state_dict(),
                    "schedule": schedule.state_dict(),
                    "step": step + 1,
                    "seconds": time.perf_counter() - began,
                    "loss": loss.item(),
                    "history": history,
                },
                checkpoint,
            )
    trained = latents.detach().cpu()
    clusters = min(PROTOTYPES, len(trained))
    centres, _ = kmeans2(trained.numpy().astype(np.float64), clusters, seed=config.seed, minit="++")
    record = {
        "command": " ".join(shlex.quote(a) for a in ["shapegrasp", *sys.argv[1:]]),
        "train": asdict(config),
        "prior": asdict(prior),
        "seconds": round(time.perf_counter() - began, 1),
        "final_loss": float(loss.item()),
        "instances": count,
        "history": history,
    }
    save(
        out,
        model.cpu(),
        trained,
        {"prototypes": torch.from_numpy(centres.astype(np.float32))} | record,
    )
    out.with_suffix(".json").write_text(json.dumps(record, indent=2) + "\n")
    return out
