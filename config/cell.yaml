# Parameters of every node of the packing cell (rclpy reads them: --ros-args --params-file config/cell.yaml).
# Frames: world z up, metres; the container grid frame at the inner floor's min corner, 4 mm grid units.
# The numbers match tapnet_sim.config.SimConfig() (the default simulated cell); a real cell overrides them.
sim:
  ros__parameters:
    autostart: true          # configure and activate at start (no lifecycle manager on the wheels)
    depth_noise: false       # add the structured-light depth noise model to both cameras
    joint_state_hz: 10.0
    chunk_s: 0.25            # trajectories run in pieces this long: cancel and feedback between them
    prefer_egl: true         # EGL where it loads headless (all pybullet calls run on the node's main thread), else TinyRenderer
    image_qos: reliable      # sensor: sensor-data QoS (a real driver); reliable: no frame lost (the simulated cell)
source_perception:
  ros__parameters:
    mode: rgbd               # rgbd: source camera; truth: the simulator's ground truth (evaluation topic)
    image_qos: reliable      # must match the camera's: sensor or reliable
    support_z: 0.75          # table top, world z (m)
    gripper_clearance_m: 0.04
    area_min_xy: [-0.35, -0.74]   # the source tray's inner rectangle (world x, y): detections centred
    area_max_xy: [0.35, -0.18]    # elsewhere (the container's contents, boxes on the table) are left out
container_perception:
  ros__parameters:
    image_qos: reliable
    container_min_corner: [-0.2, 0.32, 0.76]
    container_size_units: [100, 100, 100]
    metres_per_unit: 0.004
    support_z: 0.75
policy:
  ros__parameters:
    policy: tapnet++-search@2h3  # make_policy spec (tapnet_policy.policies.CELL_POLICY): greedy-ems, max-contact,
                                 # tapnet++[:MODEL.pt], tapnet++-search[:MODEL.pt][@K[/D][hH]], ...
    seed: 0
    target: multi-last       # single, multi-all, multi-last
    source_kind: rand        # picks the shipped tapnet++ model together with target
    metres_per_unit: 0.004
    placement_clearance_m: 0.004    # boxes planned this much larger: room to lower one into its slot (the
                                    # motion planner's size margin; tapnet-cell --motion teleport sets 0)
    container_size_units: [100, 100, 100]
    container_min_corner: [-0.2, 0.32, 0.76]
    source_min_xy: [-0.35, -0.74]   # source tray, inner rectangle (world x, y)
    source_max_xy: [0.35, -0.18]
    source_wall_top_z: 1.0          # its walls' tops: a face below them that looks into a wall is not graspable
motion_executor:
  ros__parameters:
    mode: plan               # plan: MotionPlanner + arm; teleport: the simulator moves the box
    metres_per_unit: 0.004
    sample_hz: 250.0
    container_min_corner: [-0.2, 0.32, 0.76]
    cup_length_m: 0.30
    cup_radius_m: 0.02
cell_orchestrator:
  ros__parameters:
    episodes: 1
    seed: 0
    box_count: 20
    generator: rand
    stacked: true
    target: multi-last
    container_size_units: [100, 100, 100]
    metres_per_unit: 0.004
    timeout_s: 60.0
    max_scene_retries: 2
    measure_held: true       # re-measure a picked box with an uncertain extent before placing it (paper 3.1)
    measure_free: true       # with measure_held, also measure every free box with an uncertain extent before deciding
    recorded_events: "chosen_pick/markers"  # start once a recorder subscribes to these (comma-separated; "" for none)
recorder:
  ros__parameters:
    path: cell_bag
