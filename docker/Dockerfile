# prefmpc on the official ROS 2 Jazzy image: the native steps of docs/install.md, nothing else.
#   docker build -f docker/Dockerfile -t prefmpc .
#   docker run --rm prefmpc <package> <executable> [ros args...]   e.g. prefmpc_plant plant
FROM ros:jazzy-ros-base

# Python dependencies that Ubuntu 24.04 does not package, next to the ROS ones it does.
RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-numpy python3-scipy python3-yaml python3-matplotlib python3-tqdm \
        python3-pandas ros-jazzy-rosbag2-storage-mcap \
    && rm -rf /var/lib/apt/lists/*
COPY requirements-native.txt /tmp/requirements-native.txt
RUN pip3 install --break-system-packages --no-cache-dir -r /tmp/requirements-native.txt

WORKDIR /ws
COPY src /ws/src
RUN . /opt/ros/jazzy/setup.sh && colcon build

COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["prefmpc_bringup", "prefmpc", "run"]
