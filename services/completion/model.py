"""The shape prior: an MLP f(x; θ, z) predicting signed distance in metres (IGR-style).

Softplus activations keep ∇f smooth for the normal and Eikonal terms; the input is skipped
into the middle layer (as in DeepSDF); the geometric initialisation of IGR starts f as the
distance to a sphere. One latent z per training shape (auto-decoder).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path

import torch
from torch import nn


@dataclass(frozen=True)
class PriorConfig:
    latent_dim: int = 64
    hidden: int = 128
    layers: int = 5
    scale: float = 0.15
    """Input metres are divided by this: 30 cm objects span about ±1."""
    centre_z: float = 0.10
    beta: float = 100.0
    """Softplus sharpness."""


class ShapePrior(nn.Module):
    def __init__(self, config: PriorConfig = PriorConfig()) -> None:
        super().__init__()
        self.config = config
        width, inputs = config.hidden, 3 + config.latent_dim
        self.skip = config.layers // 2
        self.linears = nn.ModuleList()
        for layer in range(config.layers):
            fan_in = inputs if layer == 0 else width
            fan_out = width - inputs if layer + 1 == self.skip else width
            self.linears.append(nn.Linear(fan_in, fan_out))  # the skip layer's input: h ++ input
        self.out = nn.Linear(width, 1)
        self.activation = nn.Softplus(beta=config.beta)
        self._geometric_init()

    def _geometric_init(self, radius: float = 0.4) -> None:
        for linear in self.linears:
            nn.init.normal_(linear.weight, 0.0, math.sqrt(2) / math.sqrt(linear.out_features))
            nn.init.zeros_(linear.bias)
        nn.init.normal_(self.out.weight, math.sqrt(math.pi) / math.sqrt(self.config.hidden), 1e-4)
        nn.init.constant_(self.out.bias, -radius)

    def forward(self, points: torch.Tensor, latent: torch.Tensor) -> torch.Tensor:
        """Signed distance in metres of `points` (B×N×3, metres) for latents (B×L)."""
        return self.layer_inputs(points, latent)[0]

    def layer_inputs(
        self,
        points: torch.Tensor,
        latent: torch.Tensor,
    ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """(signed distance, each hidden layer's pre-activations B×N×width)."""
        c = self.config
        shift = points.new_tensor([0.0, 0.0, c.centre_z])
        x = (points - shift) / c.scale
        inputs = torch.cat([x, latent[:, None, :].expand(-1, x.shape[1], -1)], dim=-1)
        h, pre = inputs, []
        for layer, linear in enumerate(self.linears):
            if layer == self.skip:
                h = torch.cat([h, inputs], dim=-1) / math.sqrt(2)
            pre.append(linear(h))
            h = self.activation(pre[-1])
        return self.out(h)[..., 0] * c.scale, pre


def save(path: Path, model: ShapePrior, latents: torch.Tensor, extra: dict) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {"config": asdict(model.config), "state": model.state_dict(), "latents": latents}
    torch.save(payload | extra, path)


def load(path: Path, device: str = "cpu") -> tuple[ShapePrior, torch.Tensor, dict]:
    """(model in eval mode, training latents, the rest of the checkpoint)."""
    payload = torch.load(path, map_location=device, weights_only=False)
    model = ShapePrior(PriorConfig(**payload.pop("config")))
    model.load_state_dict(payload.pop("state"))
    return model.to(device).eval(), payload.pop("latents").to(device), payload
