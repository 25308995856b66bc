# The tapnet packing cell on a full ROS 2 Jazzy install (Ubuntu 24.04, Python 3.12), built with colcon.
# Not built here: this machine has no Docker engine. Build from the repository root:
#   docker build -f docker/Dockerfile -t tapnet-cell .
FROM ros:jazzy
RUN apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      python3-pip python3-venv iproute2 util-linux libusb-1.0-0 libgl1 libegl1 build-essential cmake git \
      ros-jazzy-sensor-msgs ros-jazzy-visualization-msgs ros-jazzy-trajectory-msgs ros-jazzy-std-srvs \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /ws
COPY requirements.txt /ws/requirements.txt
# The Python deps of the algorithm packages (torch CPU, numba, pybullet, open3d, ruckig, rosbags, ...).
# torch first from the CPU index: PyPI's Linux torch==2.13.0 is the CUDA build (GBs, and triton).
# On Python 3.12 pybullet 3.2.7 and ur-analytic-ik have no wheel and build from source (hence the
# compilers above; ur-analytic-ik's CMake fetches Eigen with git).
RUN pip3 install --break-system-packages --no-cache-dir --index-url https://download.pytorch.org/whl/cpu torch==2.13.0 \
    && pip3 install --break-system-packages --no-cache-dir -r requirements.txt
COPY msg /ws/src/tapnet_interfaces
COPY src /ws/src/tapnet
COPY config /ws/config
COPY models /ws/models
RUN . /opt/ros/jazzy/setup.sh && colcon build --symlink-install --base-paths src
ENV ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST RMW_IMPLEMENTATION=rmw_fastrtps_cpp TAPNET_MODELS_DIR=/ws/models \
    FASTRTPS_DEFAULT_PROFILES_FILE=/ws/config/fastdds.xml
COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["python3", "-m", "tapnet_policy.nodes.launch_cell", "--episodes", "1", "--policy", "tapnet++-search@2h3", "--out", "/out", \
     "--params", "/ws/config/cell.yaml"]
