"""Both perception nodes in a loopback-only namespace report each camera frame on ``/diagnostics``: a good
frame OK with its result published, a frame of NaN depth ERROR with nothing published, so the source's
last scene stays latched instead of an empty one that would tell the cell the source is empty; a frame
of an empty source area is a clean frame, published as an empty scene."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import ros_support  # noqa: E402

TABLE_Z = 0.75
CONTAINER_CORNER = (-0.2, 0.32, 0.76)


@pytest.fixture(scope="module")
def probe(tmp_path_factory):
    return ros_support.run_probe(__file__, tmp_path_factory, timeout_s=240)


@pytest.mark.parametrize("camera", ["source_camera", "container_camera"])
def test_perception_nodes__a_good_frame_is_reported_and_published(probe, camera):
    seen = probe[1][camera]
    assert seen["good"]["published"] >= 1
    assert seen["good"]["level"] in (0, 1) and seen["good"]["stamp_matches"]  # OK, or WARN with a caveat


def test_source_node__a_good_frame_reports_its_boxes(probe):
    good = probe[1]["source_camera"]["good"]
    assert good["level"] == 0 and good["values"]["status"] == "ok" and good["values"]["boxes"] == "1"


def test_source_node__an_empty_source_area_is_a_clean_frame_with_an_empty_scene(probe):
    empty = probe[1]["source_camera"]["empty"]
    assert empty["level"] == 0 and empty["values"]["status"] == "no_boxes" and empty["values"]["boxes"] == "0"
    assert empty["published"] >= 1 and empty["boxes_published"] == [0] * empty["published"]


@pytest.mark.parametrize("camera", ["source_camera", "container_camera"])
def test_perception_nodes__a_nan_depth_frame_is_refused_and_publishes_nothing(probe, camera):
    refused = probe[1][camera]["refused"]
    assert refused["level"] == 2 and refused["stamp_matches"]
    assert refused["message"].startswith("frame refused: bad_input") and "depth" in refused["message"]
    assert refused["refused_frames"] == [[refused["stamp_ns"], refused["message"]]]
    assert refused["published"] == 0  # the last good result stays latched


def probe_main(out: str) -> None:
    """Both perception nodes, fed one rendered frame each, then one frame of NaN depth each."""
    import subprocess

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import CameraInfo, Image
    from std_msgs.msg import Header
    from tapnet_interfaces.msg import ContainerState, SourceScene
    from tapnet_perception.nodes import frame_status
    from tapnet_perception.nodes.convert import LATCHED, array_to_image, camera_info, image_qos, matrix_to_pose, \
        stamp_ns
    from tapnet_perception.synthetic_rgbd import SyntheticBox, render, top_down_camera

    def pose(xyz):
        matrix = np.eye(4)
        matrix[:3, 3] = xyz
        return matrix

    processes = [subprocess.Popen([sys.executable, "-m", f"tapnet_perception.nodes.{name}", "--ros-args",
                                   "-p", "image_qos:=reliable"], env=ros_support.ros_env())
                 for name in ("source_perception_node", "container_perception_node")]
    rclpy.init()
    node = rclpy.create_node("probe")
    results = {"source_camera": [], "container_camera": []}
    statuses = {"source_camera": [], "container_camera": []}
    node.create_subscription(SourceScene, "source_scene", results["source_camera"].append, LATCHED)
    node.create_subscription(ContainerState, "container_state", results["container_camera"].append, LATCHED)

    def on_diagnostics(msg):
        for entry in msg.status:
            if entry.hardware_id in statuses:
                statuses[entry.hardware_id].append((msg, entry))

    node.create_subscription(DiagnosticArray, frame_status.TOPIC, on_diagnostics, 10)
    sensor = image_qos("reliable")
    try:
        views = {"source_camera": ((0.0, -0.45), [SyntheticBox((0.12, 0.1, 0.1), pose((0.0, -0.45, TABLE_Z + 0.05)))],
                                   TABLE_Z),
                 "container_camera": ((0.0, 0.52), [], CONTAINER_CORNER[2])}
        frames, publishers = {}, {}
        for camera, (centre, boxes, floor_z) in views.items():
            K, world_T_camera = top_down_camera(centre, floor_z + 1.0)
            frames[camera] = (K, render(boxes, K, world_T_camera, floor_z))
            frames[camera + " empty"] = (K, render([], K, world_T_camera, floor_z))
            camera_pose = PoseStamped(pose=matrix_to_pose(world_T_camera))
            camera_pose.header.frame_id = "world"
            node.create_publisher(PoseStamped, f"{camera}/pose", LATCHED).publish(camera_pose)
            publishers[camera] = {kind: node.create_publisher(Image, f"{camera}/{kind}/image_raw", sensor)
                                  for kind in ("color", "depth")}
            publishers[camera]["info"] = node.create_publisher(CameraInfo, f"{camera}/camera_info", sensor)

        def send(camera: str, nan_depth: bool, empty: bool = False):
            K, frame = frames[camera + " empty" if empty else camera]
            depth = np.full_like(frame.depth, np.nan) if nan_depth else frame.depth
            stamped = Header(stamp=node.get_clock().now().to_msg(), frame_id=camera)
            publishers[camera]["color"].publish(array_to_image(frame.color, stamped))
            publishers[camera]["depth"].publish(array_to_image(depth, stamped))
            publishers[camera]["info"].publish(camera_info(K, depth.shape[1], depth.shape[0], stamped))
            return stamp_ns(stamped.stamp)

        def frame_report(camera: str, nan_depth: bool, empty: bool = False) -> dict:
            """Send frames until one has its status reported (the first compiles the numba kernels: up to a
            minute on a loaded machine); that status, and how many results of the frames sent were published
            within a second after it."""
            sent: set[int] = set()
            for step in range(3600):
                if step % 20 == 0:
                    sent.add(send(camera, nan_depth, empty))
                rclpy.spin_once(node, timeout_sec=0.05)
                reported = [(msg, entry) for msg, entry in statuses[camera]
                            if int(next(kv.value for kv in entry.values if kv.key == "frame_stamp_ns")) in sent]
                if reported:
                    break
            else:
                raise TimeoutError(f"no status of a {camera} frame")
            msg, entry = reported[-1]
            values = {kv.key: kv.value for kv in entry.values}
            for _ in range(20):
                rclpy.spin_once(node, timeout_sec=0.05)
            return {"level": int.from_bytes(entry.level, "little") if isinstance(entry.level, bytes) else int(entry.level),
                    "message": entry.message, "values": values, "stamp_ns": int(values["frame_stamp_ns"]),
                    "stamp_matches": stamp_ns(msg.header.stamp) == int(values["frame_stamp_ns"]),
                    "published": sum(stamp_ns(r.header.stamp) in sent for r in results[camera]),
                    "boxes_published": [len(r.boxes) for r in results[camera]
                                        if stamp_ns(r.header.stamp) in sent and hasattr(r, "boxes")],
                    "refused_frames": [list(r) for r in frame_status.refused_frames(msg, camera)]}

        seen = {}
        for camera in ("source_camera", "container_camera"):
            good = frame_report(camera, nan_depth=False)
            statuses[camera].clear()
            seen[camera] = {"good": good, "refused": frame_report(camera, nan_depth=True)}
        statuses["source_camera"].clear()
        seen["source_camera"]["empty"] = frame_report("source_camera", nan_depth=False, empty=True)
        ros_support.report_probe(seen)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        ros_support.stop(processes)


if __name__ == "__main__" and sys.argv[1] == "probe":
    probe_main(sys.argv[2])
