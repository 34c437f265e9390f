# A 1 kg mass on a frictionless line pushed by a force: the smallest plant, linear. State
# (position, velocity), input the force |F| <= 1 N, output the position. Continuous model,
# discretized with zero-order hold at Ts. Format: models/oscillating_masses.yaml.
name: double_integrator
Ts: 0.2
Ac:
  - [0.0, 1.0]
  - [0.0, 0.0]
Bc:
  - [0.0]
  - [1.0]
C:
  - [1.0, 0.0]
u_min: -1.0
u_max: 1.0
x0_min: [-0.5, -0.1]
x0_max: [0.5, 0.1]
state_names: [p, v]
state_units: [m, m/s]
output_names: [p]
output_units: [m]
input_names: [F]
input_units: [N]
