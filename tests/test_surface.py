"""Coarse-to-fine marching cubes (services/completion/surface.py) on a sphere's exact SDF."""

import numpy as np
import pytest

from shapegrasp.services.completion.surface import Grid, coarse_to_fine, extract

RADIUS = 0.05
PITCH = 0.003
LOW, HIGH = [-0.08, -0.08, -0.02], [0.08, 0.08, 0.14]
"""a box around the sphere, m"""


def sphere(points: np.ndarray) -> np.ndarray:
    return np.linalg.norm(points - [0.0, 0.0, 0.06], axis=1) - RADIUS


def test_the_field_is_exact_wherever_the_surface_passes_and_evaluated_on_few_nodes():
    evaluated = []

    def counted(points: np.ndarray) -> np.ndarray:
        evaluated.append(len(points))
        return sphere(points)

    grid = Grid.covering(LOW, HIGH, PITCH, 4)
    values = coarse_to_fine(counted, grid, coarse_factor=4)
    exact = sphere(grid.points()).reshape(grid.shape)
    crossing = np.abs(exact) < PITCH * np.sqrt(3)
    assert np.allclose(values[crossing], exact[crossing])
    assert np.all(np.sign(values) == np.sign(exact))
    assert sum(evaluated) < 0.35 * exact.size


def test_only_needed_nodes_are_evaluated_at_the_fine_pitch():
    grid = Grid.covering(LOW, HIGH, PITCH, 4)
    needed = np.zeros(grid.shape, bool)
    needed[: grid.shape[0] // 2] = True
    values = coarse_to_fine(sphere, grid, needed, coarse_factor=4)
    exact = sphere(grid.points()).reshape(grid.shape)
    crossing = np.abs(exact) < PITCH * np.sqrt(3)
    assert np.allclose(values[crossing & needed], exact[crossing & needed])
    assert not np.allclose(values[crossing & ~needed], exact[crossing & ~needed])


def test_a_coarse_factor_other_than_a_power_of_two_is_refused():
    grid = Grid.covering(LOW, HIGH, PITCH, 6)
    with pytest.raises(ValueError, match="power of 2"):
        coarse_to_fine(sphere, grid, coarse_factor=6)


def test_a_sphere_comes_out_closed_with_its_volume():
    mesh = extract(sphere, LOW, HIGH, PITCH)
    assert mesh.is_watertight
    assert mesh.volume == pytest.approx(4 / 3 * np.pi * RADIUS**3, rel=0.02)
