"""``tapnet-physics-check``: does the analytic stability rule agree with pybullet physics?

Episodes are packed with random valid pairs, which reach far more marginal placements than a good
policy would. After each placement the receiving container's boxes are rebuilt in pybullet exactly
where the environment put them, on a floor without walls (the rule never counts on walls), and
simulated for ``SETTLE_S``. A placement *stays put* when no box of the container moved more than
``MOVE_TOL_UNITS`` or tilted more than ``TILT_TOL_DEG``.

The rule is also checked from the other side: at each step a few pairs that fit and are accessible
but were judged unstable are simulated the same way, to report how many of them really fall (a rule
that is too cautious wastes space).
"""
from __future__ import annotations

import argparse
import math
import sys
from dataclasses import asdict, dataclass

import numpy as np
import pybullet as p
from tqdm import tqdm

from .baselines import RandomPolicy
from .container import Placement
from .env import EnvConfig, TapEnv
from .files import write_json
from .instances import make_instances
from .settings import Target
from .stability import SHRINK

METRES_PER_UNIT = 0.004
"""Grid unit in metres, the cell's default scale (100 units = 0.4 m container)."""
SETTLE_S = 1.0
"""Simulated seconds after a placement before measuring."""
MOVE_TOL_UNITS = 1.0
"""A box that moved further than this (grid units) fell."""
TILT_TOL_DEG = 3.0
"""A box that tilted more than this fell."""
FRICTION = 0.5
"""Coulomb friction of box on box and box on floor (cardboard)."""
PHYSICS_HZ = 240


@dataclass(frozen=True)
class PhysicsReport:
    """Counts of placements by verdict of the rule and outcome in physics."""

    judged_stable: int
    stable_moved: int
    judged_unstable: int
    unstable_moved: int
    stable_on_boxes: int
    """Judged-stable placements that rest on other boxes (the floor ones are trivially stable)."""
    stable_on_boxes_moved: int

    @property
    def stable_stay_rate(self) -> float:
        return 1.0 - self.stable_moved / max(1, self.judged_stable)

    @property
    def unstable_fall_rate(self) -> float:
        return self.unstable_moved / max(1, self.judged_unstable)


def _centre(placement: Placement) -> np.ndarray:
    return (np.array(placement.position) + 0.5 * np.array(placement.extent)) * METRES_PER_UNIT


def moved_in_physics(client: int, placements: list[Placement]) -> bool:
    """Rebuild ``placements`` in pybullet, simulate, and say whether anything moved or tipped."""
    p.resetSimulation(physicsClientId=client)
    p.setGravity(0, 0, -9.81, physicsClientId=client)
    p.setTimeStep(1.0 / PHYSICS_HZ, physicsClientId=client)
    floor = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=client)
    p.createMultiBody(0, floor, physicsClientId=client)
    bodies = []
    for pl in placements:
        half = 0.5 * np.array(pl.extent) * METRES_PER_UNIT
        shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half.tolist(), physicsClientId=client)
        mass = float(np.prod(np.array(pl.extent) * METRES_PER_UNIT)) * 150.0  # 150 kg/m^3, a filled box
        body = p.createMultiBody(mass, shape, basePosition=_centre(pl).tolist(), physicsClientId=client)
        p.changeDynamics(body, -1, lateralFriction=FRICTION, restitution=0.0, physicsClientId=client)
        bodies.append(body)
    for _ in range(int(SETTLE_S * PHYSICS_HZ)):
        p.stepSimulation(physicsClientId=client)
    for pl, body in zip(placements, bodies):
        pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=client)
        shift = np.linalg.norm(np.array(pos) - _centre(pl)) / METRES_PER_UNIT
        tilt = math.degrees(2 * math.acos(min(1.0, abs(orn[3]))))
        if shift > MOVE_TOL_UNITS or tilt > TILT_TOL_DEG:
            return True
    return False


def _rejected_pairs(env: TapEnv, rng: np.random.Generator, count: int) -> list[tuple[int, int]]:
    """Up to ``count`` pairs that fit and are accessible but that the rule judged unstable."""
    obs = env.observation
    ext = obs.state_sizes
    fits_xy = ((ext[:, None, 0] <= obs.ems[None, :, 3]) & (ext[:, None, 1] <= obs.ems[None, :, 4])
               & obs.state_accessible[:, None])
    j, k = np.nonzero(fits_xy & ~obs.valid)
    pairs = []
    for pick in rng.permutation(len(j))[:4 * count]:
        jj, kk = int(j[pick]), int(k[pick])
        c = env.containers[int(obs.ems_container[kk])]
        x, y = (int(v) for v in obs.footprint(jj, kk))
        sx, sy, sz = (int(v) for v in ext[jj])
        z = int(c.heightmap[x:x + sx, y:y + sy].max())
        if z > 0 and z + sz <= env.config.container_size[2]:
            pairs.append((jj, kk, z))
        if len(pairs) == count:
            break
    return pairs


def check_against_physics(episodes: int, boxes: int, seed: int, rejected_per_step: int = 1,
                          shrink: float = SHRINK, progress: bool = True) -> PhysicsReport:
    """Pack ``episodes`` RAND multi-last instances at random and test every placement in physics."""
    env = TapEnv(EnvConfig(target=Target.MULTI_LAST, shrink=shrink))
    policy, rng = RandomPolicy(seed), np.random.default_rng(seed)
    client = p.connect(p.DIRECT)
    counts = np.zeros(6, dtype=int)
    try:
        for inst in tqdm(make_instances("rand", episodes, boxes, seed), desc="physics check",
                         disable=not progress, unit="ep"):
            env.reset(inst)
            while not env.done:
                for j, k, z in _rejected_pairs(env, rng, rejected_per_step):
                    obs = env.observation
                    c = env.containers[int(obs.ems_container[k])]
                    x, y = (int(v) for v in obs.footprint(j, k))
                    trial = Placement(box=j // 6, state=j % 6, position=(x, y, z),
                                      extent=tuple(int(v) for v in obs.state_sizes[j]))
                    counts[2] += 1
                    counts[3] += moved_in_physics(client, c.placements + [trial])
                _, _, _, info = env.step(*policy.select(env))
                placements = env.containers[info["placed_in"]].placements
                moved = moved_in_physics(client, placements)
                on_boxes = placements[-1].position[2] > 0
                counts[[0, 1, 4, 5]] += [1, moved, on_boxes, moved and on_boxes]
    finally:
        p.disconnect(client)
    return PhysicsReport(*(int(c) for c in counts))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="tapnet-physics-check", description=__doc__.split("\n")[0])
    ap.add_argument("--episodes", type=int, default=30)
    ap.add_argument("--boxes", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--shrink", type=float, default=SHRINK, help="hull scale of the stability rule")
    ap.add_argument("--out", help="write the JSON here")
    args = ap.parse_args(argv)
    report = check_against_physics(args.episodes, args.boxes, args.seed, shrink=args.shrink)
    doc = {**asdict(report), "stable_stay_rate": report.stable_stay_rate,
           "unstable_fall_rate": report.unstable_fall_rate, "seed": args.seed,
           "episodes": args.episodes, "boxes": args.boxes, "shrink": args.shrink}
    print(f"judged stable   {report.judged_stable:5d}  stayed put {report.stable_stay_rate:.4f}")
    print(f"  of them on boxes {report.stable_on_boxes:5d}  moved {report.stable_on_boxes_moved}")
    print(f"judged unstable {report.judged_unstable:5d}  really fell {report.unstable_fall_rate:.4f}")
    if args.out:
        write_json(args.out, doc)
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
