# Gymnasium's Pendulum-v1 swing-up (docs/gymnasium.md): a rod of mass 1 kg and length 1 m, its
# torque limited to 2 N m (m g l / 2 = 5 N m: it must swing up), 20 Hz. Gymnasium's angle is 0
# upright; the tool reads the unwrapped angle from the environment's state, not the observation's
# cos and sin, and writes every start state x_0 ~ p(x_0) into it (hanging down, at rest).
name: gym-pendulum
seed: 0
system:
  kind: gymnasium
  id: Pendulum-v1
  states:
    - {name: dtheta, read: "unwrapped.state[1]", unit: rad/s}
    - {name: theta, read: "unwrapped.state[0]", unit: rad, angle: true, target: 0.0, scale: 1.0}
  actions:
    - {name: torque, unit: N m}     # u_max: the environment's bound, 2 N m
  start: task
# dt: the environment's, 0.05 s
control:
  hold: zero_order
initial_state:
  mean: [0.0, 3.141592653589793]        # hanging down, at rest
  covariance: {diagonal: [0.01, 0.01]}
measurement_noise: [0.001, 0.001]   # the environment is exact; a little noise keeps the GP posed
cost:
  kind: saturating
  width: 0.5       # m, of the tip's distance from upright
horizon:
  initial: 3.0     # s (60 steps)
  max: 3.0
policy:
  kind: rbf
  basis_functions: 30
random_rollouts:
  count: 1
  duration: 3.0
policy_searches: 10
model: {}
optimizer:
  policy_iterations: 100
evaluation:
  rollouts: 1000
  duration: 3.0
  distance_bins: [0.1, 0.3, 1.0]
  success_distance: 0.1   # m: the tip within 10 cm of upright at the end
  failure_distance: 1.0   # m: the rod below horizontal at the end
  abort: {}
