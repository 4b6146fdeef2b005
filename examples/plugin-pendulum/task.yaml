# Pendulum swing-up on a frictional joint: a system that lives outside the package, as a plug-in
# (pendulum.py beside this file; docs/plugins.md explains how to write one).
# The motor's 2.5 N m cannot hold the rod out horizontally (m g l/2 = 4.9 N m): the policy
# must pump energy in over several swings, then catch and balance the rod upright.
name: plugin-pendulum
seed: 0
system:
  kind: python
  entry: pendulum:FrictionalPendulum   # module:Name, looked up in system.path first
  path: .                              # relative to this file (the default)
  params: {m: 1.0, l: 1.0, b: 0.01, c: 0.05}   # the others keep the plug-in's defaults
dt: 0.1            # s
control:
  hold: zero_order  # u_max defaults to the plug-in's actuator limit, 2.5 N m
initial_state:
  mean: [0.0, 0.0]                          # hanging down, at rest
  covariance: {diagonal: [0.01, 0.01]}
measurement_noise: [0.01, 0.01]
cost:
  kind: saturating
  width: 0.5       # m, of the distance of the tip from the upright target
  target: [null, 3.141592653589793]   # upright; the rate "don't care"
horizon:
  initial: 4.0     # s
  max: 4.0
policy:
  kind: rbf
  basis_functions: 30
random_rollouts:
  count: 1
  duration: 4.0    # s
policy_searches: 8
model: {}
optimizer:
  policy_iterations: 100
evaluation:
  rollouts: 1000
  duration: 4.0
  distance_bins: [0.1, 0.3, 1.0]
  success_distance: 0.1   # m: the tip within 10 cm of upright at the end
  failure_distance: 1.0   # m: the rod below horizontal at the end
  abort: {}
