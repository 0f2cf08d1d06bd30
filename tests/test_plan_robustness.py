"""Which of the best grasps a run executes: the one that holds wherever the palm lands."""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from shapegrasp.services.planner.robustness import (
    ANGLE_SIGMA,
    POSITION_SIGMA,
    given_up_after,
    held_share,
    most_robust,
    perturbed,
)


def test_perturbed_palms_scatter_by_millimetres_and_degrees_and_repeat_for_a_seed():
    palm = np.eye(4)
    palm[:3, :3] = Rotation.from_euler("xyz", [0.3, -0.2, 1.0]).as_matrix()
    palm[:3, 3] = [0.05, -0.02, 0.12]
    poses = perturbed(palm, 400, seed=3)
    assert poses.shape == (400, 4, 4)
    assert np.array_equal(poses, perturbed(palm, 400, seed=3))
    assert not np.array_equal(poses, perturbed(palm, 400, seed=4))
    offsets = poses[:, :3, 3] - palm[:3, 3]
    assert np.allclose(offsets.std(axis=0), POSITION_SIGMA, rtol=0.2)
    turns = Rotation.from_matrix(poses[:, :3, :3] @ palm[:3, :3].T).as_rotvec()
    assert np.allclose(turns.std(axis=0), ANGLE_SIGMA, rtol=0.2)
    assert np.allclose(np.linalg.det(poses[:, :3, :3]), 1.0)


def test_the_share_that_held_counts_every_trial_that_scored():
    assert held_share([0.0, 12.5, 300.0, 0.0]) == 0.5
    assert held_share([]) == 0.0


def test_the_most_robust_grasp_wins_and_the_better_ranked_of_equals():
    assert most_robust([0.5, 1.0, 0.83]) == 1
    assert most_robust([0.67, 0.33, 0.67]) == 0
    assert most_robust([0.0, 0.0]) == 0


def test_a_grasp_is_given_up_once_its_trials_show_it_can_at_best_tie_the_one_to_beat():
    assert given_up_after([1.0, 0.0, 0.0], trials=6, to_beat=4) == 3  # at most 1 + 3 = 4
    assert given_up_after([1.0, 0.0], trials=6, to_beat=4) is None  # still up to 5
    assert given_up_after([0.0], trials=6, to_beat=5) == 1
    assert given_up_after([0.0] * 6, trials=6, to_beat=-1) is None  # nothing to beat yet
    assert given_up_after([0.0] * 6, trials=6, to_beat=0) == 6  # 0 of 6 ties 0 of 6


def test_giving_up_grasps_that_cannot_win_executes_the_grasp_that_every_trial_would():
    """Tried as a run tries them: in rank order, each against the most robust before it,
    until one holds in every trial."""
    rng = np.random.default_rng(5)
    trials = 6
    saved = 0
    for _ in range(2000):
        outcomes = rng.random((5, trials)) < rng.uniform(0.2, 1.0, (5, 1))
        full, raced = [], []
        for held in outcomes:
            qualities = [float(h) for h in held]
            to_beat = round(max(raced) * trials) if raced else -1
            done = given_up_after(qualities, trials, to_beat)
            full.append(held_share(qualities))
            raced.append(held_share(qualities[:done]))
            saved += trials - (done or trials)
            if full[-1] == 1.0:
                break
        assert most_robust(raced) == most_robust(full)
        assert max(raced) == max(full)
    assert saved > 0
