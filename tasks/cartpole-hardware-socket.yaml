# The hardware cart-pole learned through the socket protocol (docs/socket-systems.md), as the
# report's rig was: the tool sees only what the system measures. Start the reference server
# first, in another terminal:
#   pilco serve-system tasks/cartpole-hardware.yaml --port 50007
# then: pilco train tasks/cartpole-hardware-socket.yaml
# Everything but the system is tasks/cartpole-hardware.yaml's.
name: cartpole-hardware-socket
seed: 0
system:
  kind: socket
  address: 127.0.0.1:50007
  timeout: 10.0    # s, the longest wait for a reply
  # The rig's facts: its states and force, and the pendulum's length for the tip distance and
  # the cost (the report needed no other parameter; the dynamics are the rig's).
  describes: {kind: cartpole, m1: 0.7, m2: 0.325, l: 0.125}
dt: 0.1
control:
  hold: zero_order
  u_max: [10.0]
initial_state:
  mean: [0.0, 0.0, 0.0, 0.0]
  covariance: {diagonal: [0.01, 0.01, 0.01, 0.01]}
measurement_noise: [0.0, 0.0, 0.0, 0.0]   # the rig's measurements are used as they come
cost:
  kind: saturating
  width: 0.07
  target: [0.0, null, null, 3.141592653589793]
horizon:
  initial: 2.5
  max: 2.5
policy:
  kind: rbf
  basis_functions: 100
random_rollouts:
  count: 2
  duration: 2.5
policy_searches: 10
model: {}
optimizer:
  policy_iterations: 300
  start_split: [theta]
evaluation:
  rollouts: 1000   # 1,000 rollouts of 2.5 s: 42 min on a real-time rig, seconds on the server
  duration: 2.5
  distance_bins: [0.02, 0.05, 0.125]
  success_distance: 0.02
  failure_distance: 0.125
  abort: {}
