"""`tapnet-perceive`: detect the source boxes of one frame folder and write their poses and precedence.

    tapnet-perceive FRAME_DIR --out detections.json [--gripper-clearance-m 0.04]

FRAME_DIR holds color.png, depth.npy and camera.json (see ``rgbd.py``). The JSON has ``status`` ('ok',
'partial_view', 'no_boxes' or 'bad_input: <why>'), ``boxes`` (each ``size`` in metres along the box's
local X, Y, Z, ``world_T_box`` 16 numbers row-major, ``uncertain`` 3 bools, ``truncated``, ``occluded``)
and the precedence ``edges`` (``kind``, ``src`` blocker, ``dst`` blocked box, ``side`` of an access block,
null for MB) among them. The exit status is 0 unless the input was bad (2).
"""
from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from .oriented_precedence import OrientedPrecedenceConfig, extract_oriented_precedence
from .precedence import edges
from .rgbd import BadInput, load_frame_folder
from .source_perception import SourcePerception, perceive_source


def detections_json(result: SourcePerception, support_z: float | None,
                    config: OrientedPrecedenceConfig = OrientedPrecedenceConfig()) -> dict:
    """The JSON document of one perception result (precedence computed over all its boxes)."""
    boxes = [{"size": box.size.tolist(), "world_T_box": box.world_T_box.flatten().tolist(),
              "uncertain": [bool(u) for u in box.uncertain], "truncated": bool(box.truncated),
              "occluded": bool(box.occluded)} for box in result.boxes]
    edge_list = []
    if result.boxes and support_z is not None:
        prec = extract_oriented_precedence(np.array([b.size for b in result.boxes]),
                                           np.array([b.world_T_box for b in result.boxes]), support_z, config)
        edge_list = [{"kind": e.kind, "src": e.src, "dst": e.dst, "side": e.side}
                     for e in edges(prec, np.ones(prec.n, bool))]
    return {"status": result.status, "boxes": boxes, "edges": edge_list}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="tapnet-perceive", description=__doc__.split("\n\n")[0])
    parser.add_argument("frame_dir", help="folder with color.png, depth.npy and camera.json")
    parser.add_argument("--out", required=True, help="detections JSON to write")
    parser.add_argument("--gripper-clearance-m", type=float, default=OrientedPrecedenceConfig.gripper_clearance_m,
                        help="depth of a face's gripper-access volume (m)")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    try:
        frame = load_frame_folder(args.frame_dir)
        result = perceive_source(frame)
        support_z = frame.support_z
    except BadInput as error:
        result, support_z = SourcePerception(status=f"bad_input: {error}", boxes=[]), None
    document = detections_json(result, support_z, OrientedPrecedenceConfig(gripper_clearance_m=args.gripper_clearance_m))
    with open(args.out, "w") as f:
        json.dump(document, f, indent=1)
    print(f"{document['status']}: {len(document['boxes'])} boxes, {len(document['edges'])} edges -> {args.out}")
    return 2 if document["status"].startswith("bad_input") else 0


if __name__ == "__main__":
    sys.exit(main())
