# The paper's oscillating masses (sec:results, eq:lin_sys): three masses (1, 0.5, 1) in a chain,
# four springs k = 2 (walls at both ends), no damping. State (p1, p2, p3, v1, v2, v3), inputs
# F1 on mass 1 and F2 on mass 3, y = positions. Continuous model, discretized with zero-order hold.
# Format: either discrete A, B, C (+ Ts) or continuous Ac, Bc, C, Ts; boxes u_min, u_max,
# x0_min, x0_max required, x_min, x_max optional (default unbounded); scalars broadcast.
# Optional: names and units of the states, outputs and inputs (lists, defaults x1.., y1.., u1..
# and ""), and `defaults:` the learning settings that suit the plant (horizon, n_steps, eps,
# c0_log10_range; none here: the paper's are the defaults). See docs/plants.md.
name: oscillating_masses
Ts: 0.2
Ac:
  - [0.0, 0.0, 0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.0, 0.0, 0.0, 1.0, 0.0]
  - [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
  - [-4.0, 2.0, 0.0, 0.0, 0.0, 0.0]
  - [4.0, -8.0, 4.0, 0.0, 0.0, 0.0]
  - [0.0, 2.0, -4.0, 0.0, 0.0, 0.0]
Bc:
  - [0.0, 0.0]
  - [0.0, 0.0]
  - [0.0, 0.0]
  - [1.0, 0.0]
  - [0.0, 0.0]
  - [0.0, 1.0]
C:
  - [1.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  - [0.0, 1.0, 0.0, 0.0, 0.0, 0.0]
  - [0.0, 0.0, 1.0, 0.0, 0.0, 0.0]
u_min: -2.0
u_max: 2.0
x_min: -.inf
x_max: .inf
x0_min: [-0.2, -0.2, -0.2, -0.05, -0.05, -0.05]
x0_max: [0.2, 0.2, 0.2, 0.05, 0.05, 0.05]
state_names: [p1, p2, p3, v1, v2, v3]
state_units: [m, m, m, m/s, m/s, m/s]
output_names: [p1, p2, p3]
output_units: [m, m, m]
input_names: [F1, F2]
input_units: [N, N]
