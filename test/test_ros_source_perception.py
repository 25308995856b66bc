"""The source perception node in a loopback-only namespace: a frame of a box resting on a smaller box
hidden under it gives the box a guessed height down to the table; the box measured held, published on
``measured_boxes``, comes back in a republished scene with its measured size and pose, certain."""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))
import ros_support  # noqa: E402

TABLE_Z = 0.75
TOP_SIZE = (0.2, 0.16, 0.12)
TOP_CENTRE = (0.0, -0.45, TABLE_Z + 0.1 + 0.06)  # on a 0.12 x 0.12 x 0.1 m box it hides completely


@pytest.fixture(scope="module")
def probe(tmp_path_factory):
    return ros_support.run_probe(__file__, tmp_path_factory, timeout_s=240)


def test_source_node__a_box_on_a_hidden_box_is_guessed_down_to_the_table(probe):
    _, seen = probe
    first = seen["before"]
    assert first["revision"] == 0 and len(first["boxes"]) == 1
    size, centre_z, uncertain = first["boxes"][0]
    assert uncertain[2] and sorted(size[:2]) == pytest.approx([0.16, 0.2], abs=0.006)
    assert size[2] == pytest.approx(0.22, abs=0.01)  # the hidden bottom put on the table


def test_source_node__a_measurement_republishes_the_frame_with_the_measured_box(probe):
    _, seen = probe
    after = seen["after"]
    assert after["revision"] == 1 and after["sequence"] == seen["before"]["sequence"] + 1
    assert after["stamp"] == seen["before"]["stamp"]  # the same frame, no new capture
    size, centre_z, uncertain = after["boxes"][0]
    assert size == pytest.approx(TOP_SIZE, abs=1e-6) and centre_z == pytest.approx(TOP_CENTRE[2], abs=1e-6)
    assert not any(uncertain)


def probe_main(out: str) -> None:
    """The source perception node alone, fed one synthetic frame, then one measured box."""
    import subprocess

    import rclpy
    from geometry_msgs.msg import PoseStamped
    from sensor_msgs.msg import CameraInfo, Image
    from std_msgs.msg import Header
    from tapnet_interfaces.msg import MeasuredBoxes, SourceScene
    from tapnet_perception.nodes.convert import LATCHED, array_to_image, camera_info, detected_box, image_qos, \
        matrix_to_pose, vector
    from tapnet_perception.synthetic_rgbd import SyntheticBox, render, top_down_camera

    def pose(xyz):
        out = np.eye(4)
        out[:3, 3] = xyz
        return out

    # reliable camera QoS: in one clean-clone run the node perceived no frame in 3 minutes; lost best-effort
    # frames (1.2 MB each) are the likely reason, not verified
    node_process = subprocess.Popen([sys.executable, "-m", "tapnet_perception.nodes.source_perception_node",
                                     "--ros-args", "-p", "image_qos:=reliable"], env=ros_support.ros_env())
    rclpy.init()
    node = rclpy.create_node("probe")
    scenes = []
    node.create_subscription(SourceScene, "source_scene", scenes.append, LATCHED)
    try:
        K, world_T_camera = top_down_camera((0.0, -0.45), TABLE_Z + 1.0)
        boxes = [SyntheticBox((0.12, 0.12, 0.1), pose((0.0, -0.45, TABLE_Z + 0.05))),
                 SyntheticBox(TOP_SIZE, pose(TOP_CENTRE), rgb=(90, 140, 200))]
        frame = render(boxes, K, world_T_camera, TABLE_Z)
        camera_pose = PoseStamped(pose=matrix_to_pose(world_T_camera))
        camera_pose.header.frame_id = "world"
        node.create_publisher(PoseStamped, "source_camera/pose", LATCHED).publish(camera_pose)
        sensor = image_qos("reliable")
        publishers = {"color": node.create_publisher(Image, "source_camera/color/image_raw", sensor),
                      "depth": node.create_publisher(Image, "source_camera/depth/image_raw", sensor),
                      "info": node.create_publisher(CameraInfo, "source_camera/camera_info", sensor)}

        def wait_for(count: int, publish_frame: bool):
            for step in range(3600):  # the first frame compiles the numba kernels: up to a minute on a loaded machine
                if publish_frame and step % 20 == 0:  # sensor QoS: resend, once a second, until the node has one
                    stamped = Header(stamp=node.get_clock().now().to_msg(), frame_id="source_camera")
                    publishers["color"].publish(array_to_image(frame.color, stamped))
                    publishers["depth"].publish(array_to_image(frame.depth, stamped))
                    publishers["info"].publish(camera_info(K, frame.depth.shape[1], frame.depth.shape[0], stamped))
                rclpy.spin_once(node, timeout_sec=0.05)
                if len(scenes) >= count:
                    return
            raise TimeoutError(f"{len(scenes)} scenes, waited for {count}")

        def summary(scene):
            return {"sequence": scene.sequence, "revision": scene.measurements_revision,
                    "stamp": [scene.header.stamp.sec, scene.header.stamp.nanosec],
                    "boxes": [[vector(b.size).tolist(), b.pose.position.z, [bool(u) for u in b.uncertain]]
                              for b in scene.boxes]}

        wait_for(1, publish_frame=True)
        for _ in range(40):  # a second frame sent meanwhile is perceived too
            rclpy.spin_once(node, timeout_sec=0.05)
        before = scenes[-1]
        measured = MeasuredBoxes(revision=1, boxes=[detected_box(0, TOP_SIZE, pose(TOP_CENTRE))])
        node.create_publisher(MeasuredBoxes, "measured_boxes", LATCHED).publish(measured)
        count = len(scenes)
        wait_for(count + 1, publish_frame=False)
        ros_support.report_probe({"before": summary(before), "after": summary(scenes[count])})
    finally:
        node.destroy_node()
        rclpy.shutdown()
        ros_support.stop([node_process])


if __name__ == "__main__" and sys.argv[1] == "probe":
    probe_main(sys.argv[2])
