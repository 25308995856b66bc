# The simulated cell in one container (tapnet-cell starts every node as its own process inside a
# loopback-only network namespace, so the container needs CAP_SYS_ADMIN for `unshare -n`).
# Not tested here: no Docker engine on this machine.
services:
  cell:
    build: {context: .., dockerfile: docker/Dockerfile}
    image: tapnet-cell
    cap_add: [SYS_ADMIN, NET_ADMIN]
    environment:
      ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST
    volumes: ["../out/docker:/out"]
    command: ["python3", "-m", "tapnet_policy.nodes.launch_cell", "--episodes", "1", "--boxes", "20",
              "--policy", "tapnet++-search@2h3", "--out", "/out", "--params", "/ws/config/cell.yaml"]
