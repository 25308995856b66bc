"""Do the teleport's gripper checks and the precedence graph agree on the true boxes of the cell's scenes?

    .venv/bin/python tools/access_agreement.py --scenes 16 --seed 0 [--boxes 20] [--out FILE]

The teleport refuses a pick when a true box rests on the chosen one or stands in the access volume of the
face the cup takes (``Scene.lying_on``, ``Scene.in_the_way``, pybullet); the policy avoids those picks by the
precedence graph (``extract_oriented_precedence``). On true boxes the two should say the same, or the
true-box cell run meets refusals (blocks only the sim sees) or is kept from picks a gripper could make
(blocks only the precedence sees). The scenes are the cell benchmark's (scene k of seed S drawn with seed
``S * 100003 + k``, RAND boxes dropped casually). It lives in ``tools/`` because it joins the sim and
perception, which import neither the other.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np
from tqdm import tqdm

from tapnet_perception.oriented_precedence import extract_oriented_precedence
from tapnet_policy.generators import generate
from tapnet_sim.cell import Cell
from tapnet_sim.nodes import teleport

TABLE_Z = 0.75
"""The source table's top (world z, m): the source perception node's ``support_z``."""


def disagreements(cell: Cell) -> dict:
    """Blocks of the cell's current source boxes that only the sim's checks or only the precedence find."""
    truth = cell.scene.boxes()
    prec = extract_oriented_precedence(np.array([b.size_m for b in truth]), np.array([b.world_T_box for b in truth]),
                                       TABLE_Z)
    out = {"mb_sim_only": [], "mb_precedence_only": [], "access_sim_only": [], "access_precedence_only": []}
    for i, box in enumerate(truth):
        lying, mb = set(cell.scene.lying_on(i)), {int(j) for j in np.flatnonzero(prec.mb[i])}
        out["mb_sim_only"] += [(i, j) for j in sorted(lying - mb)]
        out["mb_precedence_only"] += [(i, j) for j in sorted(mb - lying)]
        for axis in range(3):
            for side in range(2):
                outward = box.world_T_box[:3, axis] * (2 * side - 1)
                way = set(cell.scene.in_the_way(i, outward, teleport.ACCESS_DEPTH_M, teleport.ACCESS_TOLERANCE_M))
                ab = {int(j) for j in np.flatnonzero(prec.ab[i, axis, side]) if j != i}
                out["access_sim_only"] += [(i, axis, side, j) for j in sorted(way - ab)]
                out["access_precedence_only"] += [(i, axis, side, j) for j in sorted(ab - way)]
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenes", type=int, default=16)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--boxes", type=int, default=20)
    parser.add_argument("--out", help="JSON file for the per-scene disagreements")
    args = parser.parse_args(argv)
    scenes = []
    with Cell(prefer_egl=False) as cell:
        for k in tqdm(range(args.scenes), desc="scenes"):
            cell.scene.remove_boxes()
            rng = np.random.default_rng(args.seed * 100_003 + k)
            cell.scene.add_boxes_stacked(np.asarray(generate("rand", args.boxes, rng), dtype=np.int64), rng)
            scenes.append({"scene": k, **disagreements(cell)})
    totals = {key: sum(len(s[key]) for s in scenes) for key in scenes[0] if key != "scene"}
    print(json.dumps(totals))
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            json.dump({"args": vars(args), "totals": totals, "scenes": scenes}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
