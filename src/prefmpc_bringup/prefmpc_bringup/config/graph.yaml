# Parameters of the prefmpc graph, one section per node (ROS 2 parameter file format).
# `prefmpc run` loads this file into every node (one process or --processes); its flags
# override single values. On a native install: ros2 launch prefmpc_bringup graph.launch.py
plant:
  ros__parameters:
    model: oscillating_masses   # or a YAML model file (see prefmpc_plant/models/)
    ts: 0.0                     # sampling time [s]; 0 = the model's own (0.2 s)
    mode: lockstep              # lockstep: step on each control, publish /clock; or realtime
    horizon: 30                 # steps of an episode when a reset gives 0
mpc:
  ros__parameters:
    model: oscillating_masses   # the prediction model: the same as the plant's
    ts: 0.0
    horizon: 30                 # prediction horizon N
learner:
  ros__parameters:
    strategy: pool              # random, pool or qs
    iterations: 20              # AL iterations M
    seed: 0
    n_k: 1                      # pairs labelled per iteration (pool, random)
    diversity: Dp+d             # D^k of the acquisition: Dp+d, Dp, d, Dp*d, 1
    n_controllers: 10           # |C^0|
    n_initial: 20               # pairs of D^0
    n_pool: 280                 # unlabelled pool pairs
    n_eval: 10                  # evaluation states
    n_steps: 30                 # steps of every episode
    model: oscillating_masses
    output_dir: ""              # labels.jsonl and summary.json go here; "" = not written
    episode_timeout: 30.0       # wall seconds for a reset, an episode, a theta acknowledgement
    label_timeout: 0.0          # wall seconds for a label; 0 = wait as long as it takes
    label_resend: 10.0          # resend an unanswered query (a restarted labeller lost it); 0 = never
    max_attempts: 3
    theta_subscribers: 1        # start once this many nodes subscribe /mpc/theta (MPC, recorder)
oracle:
  ros__parameters:
    model: oscillating_masses
    eps: 0.05                   # settling band
    beta: 0.0                   # Bradley-Terry rationality; 0 = off (the paper's exact teacher)
    flip_prob: 0.0
    tie_band: 0.0
    seed: 0
recorder:
  ros__parameters:
    output: ""                  # bag folder (rosbag2 + MCAP); set by `prefmpc run --out`
    flush_period: 0.5           # seconds between forced chunk flushes (what a crash can lose)
    drain_period: 0.05          # seconds between takes of the recorded topics' queues
