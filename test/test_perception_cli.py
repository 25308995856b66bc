"""`tapnet-perceive` end to end on a frame folder, and its bad-input statuses."""
import json

import cv2
import numpy as np
from scipy.spatial.transform import Rotation

from tapnet_perception.perceive_cli import main
from tapnet_perception.synthetic_rgbd import SyntheticBox, render, top_down_camera

TABLE_Z = 0.75


def write_folder(path, frame, width=640, height=480):
    path.mkdir()
    cv2.imwrite(str(path / "color.png"), cv2.cvtColor(frame.color, cv2.COLOR_RGB2BGR))
    np.save(path / "depth.npy", frame.depth)
    (path / "camera.json").write_text(json.dumps({"width": width, "height": height, "K": frame.K.flatten().tolist(),
                                                  "world_T_camera": frame.world_T_camera.flatten().tolist(),
                                                  "table_z": TABLE_Z}))


def box(size, xyz, yaw=0.0, rgb=(200, 120, 60)):
    world_T_box = np.eye(4)
    world_T_box[:3, :3] = Rotation.from_euler("z", yaw, degrees=True).as_matrix()
    world_T_box[:3, 3] = xyz
    return SyntheticBox(size, world_T_box, rgb)


def run(tmp_path, frame, **camera):
    write_folder(tmp_path / "frame", frame, **camera)
    code = main([str(tmp_path / "frame"), "--out", str(tmp_path / "detections.json")])
    return code, json.loads((tmp_path / "detections.json").read_text())


def test_perceive_cli__box_on_a_box_gives_poses_and_an_mb_edge(tmp_path):
    K, world_T_camera = top_down_camera((0.0, -0.45), TABLE_Z + 1.0)
    frame = render([box((0.2, 0.16, 0.1), (0.0, -0.45, TABLE_Z + 0.05), 5, (60, 120, 220)),
                    box((0.08, 0.06, 0.06), (0.0, -0.45, TABLE_Z + 0.13), 40, (220, 80, 60))],
                   K, world_T_camera, TABLE_Z)
    code, out = run(tmp_path, frame)
    assert code == 0 and out["status"] == "ok" and len(out["boxes"]) == 2
    top = int(np.argmax([b["world_T_box"][11] for b in out["boxes"]]))
    assert {"kind": "MB", "src": top, "dst": 1 - top, "side": None} in out["edges"]
    assert np.allclose(sorted(out["boxes"][top]["size"][:2]), [0.06, 0.08], atol=0.002)
    assert all(len(b["world_T_box"]) == 16 and len(b["uncertain"]) == 3 for b in out["boxes"])


def test_perceive_cli__camera_info_for_another_image_size_is_bad_input(tmp_path):
    K, world_T_camera = top_down_camera((0.0, -0.45), TABLE_Z + 1.0)
    code, out = run(tmp_path, render([], K, world_T_camera, TABLE_Z), width=1280, height=960)
    assert code == 2 and out["status"].startswith("bad_input:") and out["boxes"] == [] and out["edges"] == []
