"""Does the container camera's placement check agree with where the simulator says the boxes are?

    .venv/bin/python tools/container_check_agreement.py BAG [BAG ...] [--out FILE]

Reads cell bags (``tapnet-cell``/``tapnet-cell-bench`` runs): at every ``container_state``, the placements
the latest ``cell_state`` records in that container are checked as the orchestrator checks them
(``tapnet_policy.container_check.unseen_placements`` on the perceived height map), and each is compared with
the true box of that pick in the ``sim/ground_truth`` of the same moment: *in its slot* when its true box's
top is within 5 grid units of the planned top and its footprint corner within 8 units of the planned one.
A pick's true box is the one the first ground truth after the placement shows newly out of the source.
Prints, and writes with ``--out``, the counts of checks seen/unseen against in slot/not in slot.
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np
from rosbags.rosbag2 import Reader

from tapnet_perception.nodes.convert import pose_to_matrix, stamp_ns
from tapnet_policy.container_check import unseen_placements
from tapnet_policy.nodes.bag import typestore_of

CONTAINER_MIN_CORNER = np.array([-0.2, 0.32, 0.76])
"""World position of the container's inner corner (m), as in ``config/cell.yaml``."""
TOP_TOLERANCE_UNITS, CORNER_TOLERANCE_UNITS = 5, 8
"""How far a true box may sit from its planned top and footprint corner and still be in its slot."""


def true_extent_units(box, metres_per_unit: float) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper corner (grid units, container frame) of a true box's axis-aligned bounds."""
    world_T_box = pose_to_matrix(box.pose)
    half = np.abs(world_T_box[:3, :3]) @ (np.array([box.size.x, box.size.y, box.size.z]) / 2)
    centre = world_T_box[:3, 3] - CONTAINER_MIN_CORNER
    return (centre - half) / metres_per_unit, (centre + half) / metres_per_unit


def in_slot(box, placement, metres_per_unit: float) -> bool:
    _, _, _, (x, y, z), (_, _, dz) = placement
    lo, hi = true_extent_units(box, metres_per_unit)
    return bool(abs(hi[2] - (z + dz)) < TOP_TOLERANCE_UNITS and abs(lo[0] - x) < CORNER_TOLERANCE_UNITS
                and abs(lo[1] - y) < CORNER_TOLERANCE_UNITS)


def agreement(bag: str) -> dict[str, int]:
    """Counts of checks by (seen or unseen) x (in slot or not) over one bag."""
    counts = {"seen_in_slot": 0, "unseen_in_slot": 0, "seen_not_in_slot": 0, "unseen_not_in_slot": 0}
    with Reader(bag) as reader:
        store = typestore_of(reader)
        topics = ("cell_state", "container_state", "sim/ground_truth")
        cell, truth, locations, pick_box = None, None, None, {}
        for connection, _, raw in reader.messages([c for c in reader.connections if c.topic in topics]):
            msg = store.deserialize_cdr(raw, connection.msgtype)
            if connection.topic == "cell_state":
                if cell is None or msg.episode != cell.episode:
                    pick_box, locations = {}, None
                cell = msg
            elif connection.topic == "sim/ground_truth":
                now = np.asarray(msg.location)
                if cell is not None and locations is not None and len(now) == len(locations) and cell.placements:
                    left = np.flatnonzero((now != locations) & (locations == -1))
                    pick_box.setdefault(len(cell.placements) - 1, msg.boxes[left[0]].id if len(left) else None)
                locations, truth = now, msg
            elif cell is not None and truth is not None and stamp_ns(msg.header.stamp) >= stamp_ns(cell.header.stamp):
                records = [(p.container_index, p.pick_index, p.packing_state, tuple(p.corner), tuple(p.extent))
                           for p in cell.placements]
                unseen = unseen_placements(records, msg.container_index,
                                           np.asarray(msg.heightmap).reshape(msg.length, msg.width))
                boxes = {b.id: b for b in truth.boxes}
                for record in records:
                    if record[0] != msg.container_index or pick_box.get(record[1]) is None:
                        continue
                    where = "in_slot" if in_slot(boxes[pick_box[record[1]]], record, truth.metres_per_unit) \
                        else "not_in_slot"
                    counts[f"{'unseen' if record[1] in unseen else 'seen'}_{where}"] += 1
    return counts


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bags", nargs="+", help="bag folders of cell runs")
    parser.add_argument("--out", help="write the counts as JSON here")
    args = parser.parse_args(argv)
    result = {bag: agreement(bag) for bag in args.bags}
    print(json.dumps(result, indent=1))
    if args.out:
        with open(args.out, "w") as f:
            json.dump(result, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
