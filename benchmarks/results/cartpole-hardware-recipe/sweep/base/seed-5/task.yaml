# Task 'cartpole-hardware-recipe', resolved: every default is written out.
name: cartpole-hardware-recipe
seed: 5
system: {kind: cartpole, m1: 0.7, m2: 0.325, l: 0.125, b: 0.1, g: 9.82}
dt: 0.1
control:
  hold: zero_order
  u_max: [10.0]
  delay: 0.01
initial_state:
  mean: [0.0, 0.0, 0.0, 0.0]
  covariance:
    diagonal: [0.01, 0.01, 0.01, 0.01]
  continuation: []
measurement_noise: [0.001, 0.01, 0.01, 0.001]
cost:
  kind: saturating
  width: 0.07
  exploration: 0.0
  target: [0.0, null, null, 3.141592653589793]
horizon: {initial: 2.5, max: 2.5, growth: 1.25, grow_below: 0.2}
policy: {kind: rbf, basis_functions: 100, signal_std: 1.0, noise_std: 0.01, centre_variance: null}
random_rollouts: {count: 2, duration: 2.5}
policy_searches: 15
model:
  learned_state: [x, dx, dtheta, theta]
  noise_std_floor: 0.0001
  max_signal_to_noise: 500.0
  max_length_scale_ratio: 100.0
  sparse: {inducing_points: 250, threshold: 1000, location_iterations: 100}
  predictive_variance: gp
  added_variance: null
optimizer:
  gp_iterations: 300
  policy_iterations: 300
  policy_restarts: 1
  restart_patience: null
  start_spread: 1.5
  start_spread_from: predicted_success
  start_split: [theta]
propagation: {method: moment_matching, scenarios: 10}
stopping: {successful_trials: 3, hold_policy: true, predicted_through_test: false, error_bar: 0.3}
evaluation:
  rollouts: 1000
  duration: 2.5
  distance_bins: [0.02, 0.05, 0.125]
  success_distance: 0.02
  failure_distance: 0.125
  abort: {}
reproduces: null
