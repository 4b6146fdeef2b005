# Task 'mujoco-inverted-double-pendulum', resolved: every default is written out.
name: mujoco-inverted-double-pendulum
seed: 4
system:
  kind: gymnasium
  id: InvertedDoublePendulum-v5
  make: {}
  states:
  - {name: x, read: 'unwrapped.data.qpos[0]', unit: m, angle: false, target: 0.0, scale: 1.0}
  - {name: theta1, read: 'unwrapped.data.qpos[1]', unit: rad, angle: true, target: 0.0, scale: 0.6}
  - {name: theta2, read: 'unwrapped.data.qpos[2]', unit: rad, angle: true, target: 0.0, scale: 0.6}
  - {name: dx, read: 'unwrapped.data.qvel[0]', unit: m/s, angle: false, target: null, scale: 0.0}
  - {name: dtheta1, read: 'unwrapped.data.qvel[1]', unit: rad/s, angle: false, target: null, scale: 0.0}
  - {name: dtheta2, read: 'unwrapped.data.qvel[2]', unit: rad/s, angle: false, target: null, scale: 0.0}
  actions:
  - {name: force, unit: '', scale: 1.0}
  start: task
dt: 0.05
control:
  hold: zero_order
  u_max: [1.0]
  delay: 0.0
initial_state:
  mean: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  covariance:
    diagonal: [0.0033, 0.0033, 0.0033, 0.01, 0.01, 0.01]
  continuation: []
measurement_noise: [0.001, 0.001, 0.001, 0.001, 0.001, 0.001]
cost:
  kind: saturating
  width: 0.25
  exploration: 0.0
  target: [0.0, 0.0, 0.0, null, null, null]
horizon: {initial: 2.0, max: 2.0, growth: 1.25, grow_below: 0.2}
policy: {kind: rbf, basis_functions: 50, signal_std: 1.0, noise_std: 0.01, centre_variance: null}
random_rollouts: {count: 2, duration: 1.0}
policy_searches: 10
model:
  learned_state: [x, theta1, theta2, dx, dtheta1, dtheta2]
  noise_std_floor: 0.0001
  max_signal_to_noise: 500.0
  max_length_scale_ratio: 100.0
  sparse: {inducing_points: 250, threshold: 250, location_iterations: 100}
  predictive_variance: gp
  added_variance: null
optimizer:
  gp_iterations: 300
  policy_iterations: 100
  policy_restarts: 0
  restart_centres: initial
  restarts_until: cost_below
  restart_patience: null
  start_spread: 1.0
  start_spread_from: first_search
  start_split: []
propagation: {method: moment_matching, scenarios: 10}
stopping: {successful_trials: null, hold_policy: false, predicted_through_test: false, error_bar: 0.05}
evaluation:
  rollouts: 1000
  duration: 2.0
  distance_bins: [0.05, 0.1, 0.3]
  success_distance: 0.1
  failure_distance: 0.3
  abort: {}
reproduces: null
