# Task 'cartpole-position-independent-split8', resolved: every default is written out.
name: cartpole-position-independent-split8
seed: 6
system: {kind: cartpole, m1: 0.5, m2: 0.5, l: 0.6, b: 0.1, g: 9.82}
dt: 0.1
control:
  hold: zero_order
  u_max: [10.0]
  delay: 0.0
initial_state:
  mean: [0.0, 0.0, 0.0, 0.0]
  covariance:
    diagonal: [5.0, 0.01, 0.01, 0.01]
  continuation:
  - name: narrow
    mean: null
    covariance:
      diagonal: [0.01, 0.01, 0.01, 0.01]
measurement_noise: [0.001, 0.001, 0.001, 0.001]
cost:
  kind: saturating
  width: 0.25
  exploration: -0.2
  target: [0.0, null, null, 3.141592653589793]
horizon: {initial: 4.0, max: 4.0, growth: 1.25, grow_below: 0.2}
policy: {kind: rbf, basis_functions: 200, signal_std: 1.0, noise_std: 0.01, centre_variance: null}
random_rollouts: {count: 1, duration: 2.5}
policy_searches: 12
model:
  learned_state: [x, dx, dtheta, theta]
  noise_std_floor: 0.0001
  max_signal_to_noise: 500.0
  max_length_scale_ratio: 100.0
  sparse: {inducing_points: 300, threshold: 400, location_iterations: 100}
  predictive_variance: gp
  added_variance: null
optimizer:
  gp_iterations: 300
  policy_iterations: 120
  policy_restarts: 1
  restart_centres: initial
  restarts_until: cost_below
  restart_patience: null
  start_spread: 1.5
  start_spread_from: predicted_success
  start_split: [x]
  start_split_components: 8
propagation: {method: moment_matching, scenarios: 10}
stopping: {successful_trials: 3, hold_policy: true, predicted_through_test: false, error_bar: 0.05}
evaluation:
  rollouts: 1000
  duration: 6.3
  distance_bins: [0.03, 0.1, 0.6]
  success_distance: 0.03
  failure_distance: 0.6
  abort: {}
reproduces: '3.4'
