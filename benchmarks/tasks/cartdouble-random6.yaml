# Experiment (benchmarks): benchmarks/tasks/cartdouble-random1.yaml (Table C.3) with six random
# initial rollouts (18 s) instead of one.
# Cart-double pendulum swing-up and balancing with zero-order-hold control.
# Report: section 3.7.3, Table C.3 (parameters) and Table 3.11 (results: 99.1 % success,
# 0.9 % failures).
# State order [x, dx, dtheta2, dtheta3, theta2, theta3]; angles anticlockwise from upright.
name: cartdouble-random6
seed: 0
system:
  kind: cartdouble
  m1: 0.5          # kg, cart (Table C.3)
  m2: 0.5          # kg, inner pendulum
  m3: 0.5          # kg, outer pendulum
  l2: 0.6          # m
  l3: 0.6          # m
  b: 0.1           # N s/m, cart friction (appendix B.3)
  g: 9.82          # m/s^2
dt: 0.075          # s (Table C.3)
control:
  hold: zero_order
  u_max: [20.0]    # N; Table C.3 writes "u in [-20, 20] Nm" but u is a force on the cart
initial_state:
  mean: [0.0, 0.0, 0.0, 0.0, 3.141592653589793, 3.141592653589793]  # pendulums down (Table C.3)
  covariance: {diagonal: [0.01, 0.01, 0.01, 0.01, 0.01, 0.01]}      # Sigma_0 = 1e-2 I
# std per state entry. The report simulates an idealised system without noise; we keep
# a small noise (1 mm, 1 mrad) so the GPs stay well posed. 0.01 (PILCO's software default)
# biases the GP near the upright, where the data barely move: errors in variables, the
# noise in z_t appears in both input and target, so the model learns a mean reversion
# that is not there (cart-pole: d(Delta theta)/d theta 0.164 vs 0.202 true) and the
# learned balance is underdamped (benchmarks/results/cartpole-noise-0.01.md).
measurement_noise: [0.001, 0.001, 0.001, 0.001, 0.001, 0.001]
cost:
  kind: saturating
  width: 0.5       # m, 1/a = 0.5 m (section 3.7.3; Table C.3: 1/a^2 = 1/4 m^2, consistent)
  exploration: -0.2  # b (Table C.3)
  target: [0.0, null, null, null, 0.0, 0.0]  # x = 0, theta2 = theta3 = 0 (Table C.3)
horizon:
  initial: 3.0     # s, T_init = 40 steps (Table C.3)
  max: 7.425       # s, T_max = 99 steps (Table C.3)
  growth: 1.25
  grow_below: 0.2
policy:
  kind: rbf
  basis_functions: 200  # Table C.3
random_rollouts:
  # Not given: six rollouts of T_init (18 s, 240 points), as benchmarks/tasks/pendubot-random6.yaml
  # (where six instead of one let the searches leave the spinning optimum).
  count: 6
  duration: 3.0
policy_searches: 25  # PS (Table C.3)
model:
  # Table C.3: 300 inducing points. Section 3.8.1 switches to the sparse GP above 250 points,
  # which would give more inducing points than data between 251 and 300 points: our threshold is
  # 300 instead.
  sparse: {inducing_points: 300, threshold: 300}
optimizer:
  # Not given by the report: our choices.
  gp_iterations: 300
  policy_iterations: 150
  policy_restarts: 0
evaluation:
  rollouts: 1000
  # Section 3.7.3: "1,000 controlled trajectories of 20 s length each"; 20 s is 266.7 steps of
  # 0.075 s, so we simulate 267 steps = 20.025 s.
  duration: 20.025
  # Fig. 3.30(a): four classes; the report gives 6 cm (success) and l3 = 60 cm (failure, the
  # yellow bars' edge). The 10 cm middle edge is our choice, as for the cart-pole.
  distance_bins: [0.06, 0.1, 0.6]
  success_distance: 0.06  # m, Table 3.11: success d <= 6 cm
  failure_distance: 0.6   # m, Table 3.11: failure d > l3
  abort: {}
