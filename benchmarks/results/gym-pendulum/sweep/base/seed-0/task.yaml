# Task 'gym-pendulum', resolved: every default is written out.
name: gym-pendulum
seed: 0
system:
  kind: gymnasium
  id: Pendulum-v1
  make: {}
  states:
  - {name: dtheta, read: 'unwrapped.state[1]', unit: rad/s, angle: false, target: null, scale: 0.0}
  - {name: theta, read: 'unwrapped.state[0]', unit: rad, angle: true, target: 0.0, scale: 1.0}
  actions:
  - {name: torque, unit: N m, scale: 1.0}
  start: task
dt: 0.05
control:
  hold: zero_order
  u_max: [2.0]
initial_state:
  mean: [0.0, 3.141592653589793]
  covariance:
    diagonal: [0.01, 0.01]
measurement_noise: [0.001, 0.001]
cost:
  kind: saturating
  width: 0.5
  exploration: 0.0
  target: [null, 0.0]
horizon: {initial: 3.0, max: 3.0, growth: 1.25, grow_below: 0.2}
policy: {kind: rbf, basis_functions: 30, signal_std: 1.0, noise_std: 0.01, centre_variance: null}
random_rollouts: {count: 1, duration: 3.0}
policy_searches: 10
model:
  learned_state: [dtheta, theta]
  noise_std_floor: 0.0001
  max_signal_to_noise: 500.0
  max_length_scale_ratio: 100.0
  sparse: {inducing_points: 250, threshold: 250}
optimizer:
  gp_iterations: 300
  policy_iterations: 100
  policy_restarts: 0
  restart_patience: null
  start_split: []
evaluation:
  rollouts: 1000
  duration: 3.0
  distance_bins: [0.1, 0.3, 1.0]
  success_distance: 0.1
  failure_distance: 1.0
  abort: {}
reproduces: null
