# Task 'cartdouble', resolved: every default is written out.
name: cartdouble
seed: 1
system: {kind: cartdouble, m1: 0.5, m2: 0.5, m3: 0.5, l2: 0.6, l3: 0.6, b: 0.1, g: 9.82}
dt: 0.075
control:
  hold: zero_order
  u_max: [20.0]
initial_state:
  mean: [0.0, 0.0, 0.0, 0.0, 3.141592653589793, 3.141592653589793]
  covariance:
    diagonal: [0.01, 0.01, 0.01, 0.01, 0.01, 0.01]
measurement_noise: [0.001, 0.001, 0.001, 0.001, 0.001, 0.001]
cost:
  kind: saturating
  width: 0.5
  exploration: -0.2
  target: [0.0, null, null, null, 0.0, 0.0]
horizon: {initial: 3.0, max: 7.425, growth: 1.25, grow_below: 0.2}
policy: {kind: rbf, basis_functions: 200, signal_std: 1.0, noise_std: 0.01, centre_variance: 0.1}
random_rollouts: {count: 6, duration: 3.0}
policy_searches: 25
model:
  learned_state: [x, dx, dtheta2, dtheta3, theta2, theta3]
  noise_std_floor: 0.0001
  max_signal_to_noise: 500.0
  max_length_scale_ratio: 100.0
  sparse: {inducing_points: 500, threshold: 500}
optimizer:
  gp_iterations: 300
  policy_iterations: 150
  policy_restarts: 3
  restart_patience: 3
  start_split: []
evaluation:
  rollouts: 1000
  duration: 20.025
  distance_bins: [0.06, 0.1, 0.6]
  success_distance: 0.06
  failure_distance: 0.6
  abort: {}
