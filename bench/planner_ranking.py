"""How well the planner's cheap closing score ranks candidates, and what `first_k` answers.

    .venv/bin/python bench/planner_ranking.py [--samples 100] [--gripper robotiq_2f85]

Meshes: the household test split (`services/completion/household.py`, never trained on)
and the bundled bottle. For each, every candidate that survives rejection is simulated in
the order `candidates_to_simulate` gives (best closing score first). Printed per mesh: the
Spearman rank correlation of the score with q; the recall of the 10 best q among the first
20 % by score; and for `first_k` 1 and 5 the top-1 q of the early answer (the shortest
finished prefix of chunks of 4 that holds k good grasps, as the planner answers), the
10th-best q of the full set, and the share of candidates simulated before answering. The
baseline beside it: how often the same rule picks one of the 10 best when the candidates
come in random order (200 shuffles), as an unranked planner would simulate them.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

import numpy as np
import trimesh
from scipy.stats import spearmanr

from shapegrasp.app.demo import DEMO_OBJECT
from shapegrasp.geometry.meshes import closed_mesh
from shapegrasp.schemas import PlannerParams
from shapegrasp.services.completion import household
from shapegrasp.services.planner.candidates import Rejector
from shapegrasp.services.planner.plan import candidates_to_simulate, score_chunk
from shapegrasp.services.planner.simulate import PlannerWorld, mesh_file, open_hand
from shapegrasp.sim.gripper_spec import resolve_gripper

CHUNK = 4


def early_answer(qualities: list[float], k: int) -> tuple[float, int]:
    """(top-1 q, candidates simulated) of the shortest prefix of whole chunks with k q > 0."""
    for end in range(CHUNK, len(qualities) + CHUNK, CHUNK):
        prefix = qualities[:end]
        if sum(q > 0 for q in prefix) >= k:
            return max(prefix), min(end, len(qualities))
    return max(qualities, default=0.0), len(qualities)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=100)
    parser.add_argument("--gripper", default="robotiq_2f85")
    args = parser.parse_args()
    meshes = {name: household.mesh(name) for name in household.names("test")}
    meshes["bottle"] = trimesh.load(DEMO_OBJECT, force="mesh")
    print(
        f"{'mesh':<20}{'n':>5}{'held':>6}{'rho':>7}{'recall':>8}"
        f"{'q1@1':>8}{'q1@5':>8}{'q10':>8}{'sim@1':>7}{'sim@5':>7}{'rand@1':>8}{'rand@5':>8}"
    )
    rng = np.random.default_rng(0)
    rhos, hits, shuffled = [], {1: 0, 5: 0}, {1: [], 5: []}
    for name, raw in meshes.items():
        mesh = closed_mesh(raw)
        params = PlannerParams(samples=args.samples, seed=1)
        kept = candidates_to_simulate(mesh, params, args.gripper)
        if not kept.poses:
            print(f"{name:<20}{0:>5}  every candidate rejected")
            continue
        scores = np.zeros(len(kept.poses))
        for preshape in set(kept.preshapes):  # each pose scored with its own fingers
            mine = np.array(kept.preshapes) == preshape
            rejector = Rejector(mesh, open_hand(args.gripper, preshape))
            scores[mine] = rejector.closing_scores(np.array(kept.poses)[mine], mesh.center_mass)
        with tempfile.TemporaryDirectory() as scratch:
            world = PlannerWorld(
                mesh_file(mesh, Path(scratch)), resolve_gripper(args.gripper), 0.2, 1.0
            )
            try:
                grasps = score_chunk(
                    world, kept.poses, kept.distances, kept.preshapes, False, "bench"
                )
            finally:
                world.close()
        q = [g.quality for g in grasps]
        held = sum(v > 0 for v in q)
        rho = float(spearmanr(scores, q).statistic) if held else float("nan")
        best10 = set(np.argsort(q)[::-1][:10])
        first = set(range(max(1, len(q) // 5)))
        recall = len(best10 & first) / len(best10)
        tenth = sorted(q, reverse=True)[min(9, len(q) - 1)]
        row = f"{name:<20}{len(q):>5}{held:>6}{rho:>7.2f}{recall:>8.2f}"
        shares = []
        for k in (1, 5):
            top, simulated = early_answer(q, k)
            hits[k] += top >= tenth and top > 0
            row += f"{top:>8.1f}"
            shares.append(simulated / len(q))
        row += f"{tenth:>8.1f}" + "".join(f"{s:>7.0%}" for s in shares)
        for k in (1, 5):
            picks = [early_answer(list(rng.permutation(q)), k)[0] for _ in range(200)]
            rate = float(np.mean([p >= tenth and p > 0 for p in picks]))
            shuffled[k].append(rate)
            row += f"{rate:>8.0%}"
        if held:
            rhos.append(rho)
        print(row, flush=True)
    print(
        f"\nmedian rho {statistics.median(rhos):.2f} over {len(rhos)} meshes with held grasps; "
        f"the first_k 1 answer was among the 10 best in {hits[1]} of {len(meshes)}, "
        f"first_k 5 in {hits[5]}; in random order, on average in "
        f"{sum(shuffled[1]):.1f} and {sum(shuffled[5]):.1f}"
    )


if __name__ == "__main__":
    main()
