# Cart-double pendulum swing-up and balancing with zero-order-hold control.
# Report: section 3.7.3, Table C.3 (parameters) and Table 3.11 (results: 99.1 % success,
# 0.9 % failures).
# State order [x, dx, dtheta2, dtheta3, theta2, theta3]; angles anticlockwise from upright.
# Three settings depart from Table C.3 or fill what it leaves open, each below where it is set:
# six random rollouts (not given), 500 inducing inputs (300) and three fresh policy restarts per
# search until the first predicted success (not given); the RBF centres are drawn with footnote
# 20's variance 0.1. With Table C.3's values and one random rollout
# (benchmarks/tasks/cartdouble-random1.yaml) all 25 searches kept a whip that throws the links
# past the upright (0 % success, benchmarks/results/cartdouble-random1.md); with the other two
# settings and footnote 20's centres but no restarts the whip stayed too
# (benchmarks/results/cartdouble-random6-m500-centres.md).
# Differs from benchmarks/tasks/cartdouble-random6-m500-centres-restarts3.yaml only in its name
# and the restart patience (which would have changed no stored search of that task's runs): its
# seeds go on from those runs (bench_learning.py --continue-from, which checks that and records
# the amendment in the run).
name: cartdouble
reproduces: "3.11"    # the report's results table (pilco report of a sweep shows its row)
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
  centre_variance: 0.1  # footnote 20 of section 3.7
random_rollouts:
  # Not given: six rollouts of T_init (18 s, 240 points), as benchmarks/tasks/pendubot-random6.yaml
  # (where six instead of one let the searches leave the spinning optimum).
  count: 6
  duration: 3.0
policy_searches: 25  # PS (Table C.3)
model:
  # Table C.3 gives 300. On the Pendubot 250 inducing inputs inflated the predicted spread
  # (benchmarks/notes/pendubot-random1.md: state std at step 15 3-5 times the full GP's) and kept the
  # horizon from growing; the cart-double's predictions lose the angles at 0.8 s while its trials
  # reach the target at ~1 s (benchmarks/notes/cartdouble-random1.md).
  sparse: {inducing_points: 500, threshold: 500}
optimizer:
  # Not given by the report: our choices.
  gp_iterations: 300
  policy_iterations: 150
  # Under the first model 6 of 8 fresh starts end in the whip, one in a slower swing-up with a
  # lower objective (benchmarks/notes/cartdouble-random1.md, session 16): with three restarts
  # per search seed 0 left the whip at search 7 and predicted success at search 11. The
  # searches run two starts at a time in two threads.
  policy_restarts: 3
  # In all three seeds no fresh start won a search after the warm start had won one (seed 0:
  # fresh starts won searches 1-2, seed 1 search 1, seed 2 searches 1-2; the warm start every
  # later search), so after three warm wins in a row the restarts stop: from then on they cost
  # three quarters of each search (four starts on one core) and changed nothing (session 22).
  restart_patience: 3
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
