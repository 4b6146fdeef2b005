# MuJoCo's InvertedDoublePendulum-v5 (Gymnasium, docs/gymnasium.md): balance two 0.6 m links on a
# cart. The environment ends an episode when the tip falls below 1 m; the tool counts such a
# rollout as aborted (a failure). The second angle is MuJoCo's, relative to the first link. Each
# start x_0 ~ p(x_0) is written with set_state; p(x_0) matches the environment's own reset
# (positions uniform +-0.1: variance 0.1^2 / 3; velocities normal with std 0.1).
name: mujoco-inverted-double-pendulum
seed: 0
system:
  kind: gymnasium
  id: InvertedDoublePendulum-v5
  states:
    - {name: x, read: "unwrapped.data.qpos[0]", unit: m, target: 0.0, scale: 1.0}
    - {name: theta1, read: "unwrapped.data.qpos[1]", unit: rad, angle: true, target: 0.0, scale: 0.6}
    - {name: theta2, read: "unwrapped.data.qpos[2]", unit: rad, angle: true, target: 0.0, scale: 0.6}
    - {name: dx, read: "unwrapped.data.qvel[0]", unit: m/s}
    - {name: dtheta1, read: "unwrapped.data.qvel[1]", unit: rad/s}
    - {name: dtheta2, read: "unwrapped.data.qvel[2]", unit: rad/s}
  actions:
    - {name: force, unit: ""}   # the environment's bound, 1 (times the motor's gear)
  start: task
control:
  hold: zero_order
initial_state:
  mean: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  covariance: {diagonal: [0.0033, 0.0033, 0.0033, 0.01, 0.01, 0.01]}
measurement_noise: [0.001, 0.001, 0.001, 0.001, 0.001, 0.001]
cost:
  kind: saturating
  width: 0.25      # m
horizon:
  initial: 2.0     # s (40 steps)
  max: 2.0
policy:
  kind: rbf
  basis_functions: 50
random_rollouts:
  count: 2
  duration: 1.0
policy_searches: 10
model: {}
optimizer:
  policy_iterations: 100
evaluation:
  rollouts: 1000
  duration: 2.0
  distance_bins: [0.05, 0.1, 0.3]
  success_distance: 0.1
  failure_distance: 0.3
  abort: {}
