"""How robust a planned grasp is: the share of its trials that hold when the palm is placed
a little off, as a real robot places it (calibration, tracking and the completed shape are
each off by millimetres and degrees).

One trial of a candidate is a single sample of chaotic contact physics: a grasp that held
once may have pushed the object along on the approach and held by luck. Re-simulating the
best grasps from perturbed palm poses tells a grasp that holds wherever it lands from one
that holds only where it was tried, and the run executes the first kind::

    poses = perturbed(palm, trials=6, seed=7)       # 6 × 4×4, palm frame jittered
    share = held_share(qualities)                   # of the trials' q, the share > 0

A grasp whose trials so far show it cannot hold in more of them than the most robust grasp
before it is given up (`given_up_after`): it could at best tie, and the better-ranked of
equals is executed, so the choice is that of all trials, for fewer simulations.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

POSITION_SIGMA = 0.003
"""m, per axis: how far off a robot's palm lands from the planned pose"""
ANGLE_SIGMA = np.radians(3.0)
"""rad, per axis of the rotation vector"""


def perturbed(palm: np.ndarray, trials: int, seed: int) -> np.ndarray:
    """`trials` palm poses (N×4×4, world) near `palm`: moved by Gaussian offsets and turned
    about the palm's own origin; the same for the same seed."""
    rng = np.random.default_rng(seed)
    out = np.tile(palm, (trials, 1, 1))
    out[:, :3, 3] += rng.normal(0.0, POSITION_SIGMA, (trials, 3))
    turns = Rotation.from_rotvec(rng.normal(0.0, ANGLE_SIGMA, (trials, 3))).as_matrix()
    out[:, :3, :3] = turns @ palm[:3, :3]
    return out


def trial_seed(plan_seed: int, index: int) -> int:
    """The seed of the perturbed trials of the `index`-th grasp checked from a plan."""
    return plan_seed * 7919 + index


def held_share(qualities: list[float]) -> float:
    """The share of trials that held the object (q > 0: every trial that drops it scores 0)."""
    return float(np.mean(np.asarray(qualities) > 0.0)) if qualities else 0.0


def given_up_after(qualities: list[float], trials: int, to_beat: int) -> int | None:
    """The fewest of a grasp's first trials (`qualities`: those done, in trial order) after
    which it can no longer hold in more than `to_beat` of its `trials`; None while it still
    can (`to_beat` < 0: no grasp to beat)."""
    held = 0
    for done, quality in enumerate(qualities, start=1):
        held += quality > 0.0
        if to_beat >= 0 and held + trials - done <= to_beat:
            return done
    return None


def most_robust(shares: list[float]) -> int:
    """The index of the grasp to execute: the highest share, the better-ranked of equals."""
    return max(range(len(shares)), key=lambda i: (shares[i], -i))
