# Parameters of the prefmpc graph (ROS 2 parameter-file format), for `prefmpc run` (one process
# or --processes) and graph.launch.py. Every parameter has its default where it is defined (the
# dataclasses ALConfig, PlantConfig, MPCConfig, or the node); `prefmpc run --help` and
# `ros2 param describe` list them. This file holds only what differs from those defaults, and
# the values several nodes must agree on, once: rcl gives the /** section to every node.
# Change a shared value for all with `prefmpc run --set NAME=VALUE` (or `--horizon`, ...), a
# node's own with `--set NODE.NAME=VALUE`.
/**:
  ros__parameters:
    model: oscillating_masses   # the plant; the MPC's prediction model; the labellers' outputs C
    ts: 0.0                     # sampling time [s]; 0 = the model's own (0.2 s)
    horizon: 30                 # MPC prediction horizon N: the MPC's, the learner's stability check
    n_steps: 30                 # steps of an episode: the learner's, the plant's default
    eps: 0.05                   # settling band: the learner's evaluation, the oracle, the page
