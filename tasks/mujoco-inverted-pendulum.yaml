# MuJoCo's InvertedPendulum-v5 (Gymnasium, docs/gymnasium.md): balance a 0.6 m pole on a cart.
# The environment ends an episode when the pole leans more than 0.2 rad; the tool counts such a
# rollout as aborted (a failure). State and start are MuJoCo's joint positions and velocities,
# each start x_0 ~ p(x_0) written with set_state; p(x_0) matches the environment's own reset
# (uniform +-0.01: variance 0.01^2 / 3).
name: mujoco-inverted-pendulum
seed: 0
system:
  kind: gymnasium
  id: InvertedPendulum-v5
  states:
    - {name: x, read: "unwrapped.data.qpos[0]", unit: m, target: 0.0, scale: 1.0}
    - {name: theta, read: "unwrapped.data.qpos[1]", unit: rad, angle: true, target: 0.0, scale: 0.6}
    - {name: dx, read: "unwrapped.data.qvel[0]", unit: m/s}
    - {name: dtheta, read: "unwrapped.data.qvel[1]", unit: rad/s}
  actions:
    - {name: force, unit: "N"}   # the environment's bound, 3
  start: task
control:
  hold: zero_order
initial_state:
  mean: [0.0, 0.0, 0.0, 0.0]
  covariance: {diagonal: [3.3e-5, 3.3e-5, 3.3e-5, 3.3e-5]}
measurement_noise: [0.001, 0.001, 0.001, 0.001]
cost:
  kind: saturating
  width: 0.25      # m
horizon:
  initial: 2.0     # s (50 steps)
  max: 2.0
policy:
  kind: linear     # a balancing task
random_rollouts:
  count: 1
  duration: 2.0    # random forces knock the pole over within a fraction of this
policy_searches: 6
model: {}
optimizer:
  policy_iterations: 100
evaluation:
  rollouts: 1000
  duration: 2.0
  distance_bins: [0.05, 0.1, 0.2]
  success_distance: 0.05   # m: within 5 cm of the target (cart centred, pole upright) at the end
  failure_distance: 0.2
  abort: {}
