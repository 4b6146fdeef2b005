# Task 'pendubot-two-actuators', resolved: every default is written out.
name: pendubot-two-actuators
seed: 2
system: {kind: pendubot, m2: 0.5, m3: 0.5, l2: 0.6, l3: 0.6, g: 9.82, actuated: both}
dt: 0.1
control:
  hold: zero_order
  u_max: [2.0, 2.0]
initial_state:
  mean: [0.0, 0.0, 3.141592653589793, 3.141592653589793]
  covariance:
    diagonal: [0.01, 0.01, 0.01, 0.01]
measurement_noise: [0.001, 0.001, 0.001, 0.001]
cost:
  kind: saturating
  width: 0.5
  exploration: -0.1
  target: [null, null, 0.0, 0.0]
horizon: {initial: 2.5, max: 10.0, growth: 1.25, grow_below: 0.2}
policy: {kind: rbf, basis_functions: 150, signal_std: 1.0, noise_std: 0.01, centre_variance: null}
random_rollouts: {count: 1, duration: 2.5}
policy_searches: 30
model:
  learned_state: [dtheta2, dtheta3, theta2, theta3]
  noise_std_floor: 0.0001
  max_signal_to_noise: 500.0
  max_length_scale_ratio: 100.0
  sparse: {inducing_points: 250, threshold: 250}
optimizer:
  gp_iterations: 300
  policy_iterations: 150
  policy_restarts: 1
  start_split: []
evaluation:
  rollouts: 1000
  duration: 10.0
  distance_bins: [0.06, 0.1, 0.6]
  success_distance: 0.06
  failure_distance: 0.6
  abort: {}
