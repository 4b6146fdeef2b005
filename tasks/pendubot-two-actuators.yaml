# Two-link arm with a torque motor at each joint (no longer under-actuated), zero-order hold.
# Report: section 3.7.2 "Zero-order-hold Control with Two Actuators" and Table 3.10 (dt = 0.1 s,
# u1, u2 in [-2, 2] N m; results: 98.5 % success, 1.5 % failures). Everything the report does not
# change is taken from Table C.2.
name: pendubot-two-actuators
reproduces: "3.10"    # the report's results table (pilco report of a sweep shows its row)
seed: 0
system:
  kind: pendubot
  m2: 0.5
  m3: 0.5
  l2: 0.6
  l3: 0.6
  g: 9.82
  actuated: both
dt: 0.1            # s (Table 3.10: "we increased the time discretization to 0.1 s")
control:
  hold: zero_order
  u_max: [2.0, 2.0]  # N m, inner and outer joint (Table 3.10)
initial_state:
  mean: [0.0, 0.0, 3.141592653589793, 3.141592653589793]
  covariance: {diagonal: [0.01, 0.01, 0.01, 0.01]}  # Sigma_0 = 1e-2 I (Table 3.10, V row)
# std per state entry. The report simulates an idealised system without noise; we keep
# a small noise (1 mm, 1 mrad) so the GPs stay well posed. 0.01 (PILCO's software default)
# biases the GP near the upright, where the data barely move: errors in variables, the
# noise in z_t appears in both input and target, so the model learns a mean reversion
# that is not there (cart-pole: d(Delta theta)/d theta 0.164 vs 0.202 true) and the
# learned balance is underdamped (benchmarks/results/cartpole-noise-0.01.md).
measurement_noise: [0.001, 0.001, 0.001, 0.001]
cost:
  kind: saturating
  width: 0.5
  exploration: -0.1
  target: [null, null, 0.0, 0.0]
horizon:
  # Table C.2's T_init = 2.55 s and T_max = 10.05 s are not whole numbers of 0.1 s steps and the
  # report gives no others for this experiment: our choice, the nearest whole steps below.
  initial: 2.5
  max: 10.0
  growth: 1.25
  grow_below: 0.2
policy:
  kind: rbf
  basis_functions: 150  # Table C.2 (one RBF network per actuator, section 3.7.2)
random_rollouts:
  count: 1         # not given: our choice, one rollout of T_init
  duration: 2.5
policy_searches: 30  # not given for this experiment: Table C.2's PS
model:
  sparse: {inducing_points: 250, threshold: 250}
optimizer:
  gp_iterations: 300
  policy_iterations: 150
  # A second search from a fresh initialisation, in a second thread, until the first predicted
  # success. Without it seed 0 of benchmarks/tasks/pendubot-random1.yaml stayed for 25 searches in the local
  # optimum that swings the inner link up and lets the outer one spin (predicted A_T 0.874 at
  # every search, the prediction losing the outer angle after ~1.5 s).
  policy_restarts: 1
evaluation:
  rollouts: 1000
  duration: 10.0   # s; not stated: our choice, T_max
  distance_bins: [0.06, 0.1, 0.6]  # as tasks/pendubot.yaml (middle edge our choice)
  success_distance: 0.06  # m, Table 3.10: success d <= 6 cm
  failure_distance: 0.6   # m, Table 3.10: failure d > l3
  abort: {}
