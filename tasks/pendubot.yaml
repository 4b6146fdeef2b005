# Pendubot swing-up and balancing: torque at the inner joint only, zero-order-hold control.
# Report: section 3.7.2, Table C.2 (parameters) and Table 3.9 (results: 94 % success, 5.4 % fail).
# State order [dtheta2, dtheta3, theta2, theta3]; angles anticlockwise from upright.
# Three settings depart from Table C.2 or fill what it leaves open, each below where it is set:
# six random rollouts (not given), 500 inducing inputs (250) and 40 policy searches (30). With
# Table C.2's values (benchmarks/tasks/pendubot-random1.yaml) every search of three seeds stayed
# in a whip that throws the links past the upright (0.0-0.1 % success,
# benchmarks/results/pendubot-random1.md).
name: pendubot
reproduces: "3.9"    # the report's results table (pilco report of a sweep shows its row)
seed: 0
system:
  kind: pendubot
  m2: 0.5          # kg (Table C.2)
  m3: 0.5          # kg
  l2: 0.6          # m
  l3: 0.6          # m
  g: 9.82          # m/s^2
  actuated: inner
dt: 0.075          # s (Table C.2)
control:
  hold: zero_order
  u_max: [3.5]     # N m, u in [-3.5, 3.5] N m (Table C.2)
initial_state:
  mean: [0.0, 0.0, 3.141592653589793, 3.141592653589793]  # both links down (Table C.2)
  covariance: {diagonal: [0.01, 0.01, 0.01, 0.01]}        # Sigma_0 = 1e-2 I
# std per state entry. The report simulates an idealised system without noise; we keep
# a small noise (1 mm, 1 mrad) so the GPs stay well posed. 0.01 (PILCO's software default)
# biases the GP near the upright, where the data barely move: errors in variables, the
# noise in z_t appears in both input and target, so the model learns a mean reversion
# that is not there (cart-pole: d(Delta theta)/d theta 0.164 vs 0.202 true) and the
# learned balance is underdamped (benchmarks/results/cartpole-noise-0.01.md).
measurement_noise: [0.001, 0.001, 0.001, 0.001]
cost:
  kind: saturating
  width: 0.5       # m, 1/a = 0.5 m (section 3.7.2; Table C.2: 1/a^2 = 1/4 m^2, consistent)
  exploration: -0.1  # b (Table C.2)
  target: [null, null, 0.0, 0.0]  # theta2 = theta3 = 0 (Table C.2)
horizon:
  initial: 2.55    # s, T_init = 34 steps (Table C.2)
  max: 10.05       # s, T_max = 134 steps (Table C.2)
  growth: 1.25
  grow_below: 0.2
policy:
  kind: rbf
  basis_functions: 150  # Table C.2
random_rollouts:
  # The report does not give the initial experience for the Pendubot. Its totals leave room
  # for 15-31 s: learned after 85.8 s (Table 3.9) with the first swing-up after 23 searches and
  # solved after 26 (Fig. 3.26) leaves ~15 s beside the trials; 1 + 30 trials of the horizons
  # Algorithm 2 grows from T_init make ~107 s of the 136 s of interaction. Six random rollouts of
  # T_init = 15.3 s. With one, every search of three seeds stayed in the whip; with six, seed 0
  # left it in two runs (benchmarks/results/pendubot-random6.md, pendubot-random6-m500.md).
  count: 6
  duration: 2.55
# Table C.2: PS = 30. Seed 0 predicted its first swing-up at search 23, as the report's Fig. 3.26,
# but its horizon grew more slowly afterwards: at search 30 it had reached 54 of the 134 steps,
# and that policy held the links 6.3-6.7 cm from the target, just outside the 6 cm of success
# (benchmarks/results/pendubot-random6-m500.md). Searches 31-34 grew it to 134 steps. The
# interaction stays the bound: 1.5 x 136 s (Table 3.9) for the benchmark.
policy_searches: 40
model:
  # Table C.2 gives 250. On the data of benchmarks/tasks/pendubot-random6.yaml's seed 0 (1,190
  # points, search 30) the final policy's predicted A_T is 0.60 under its FITC-250 model, 0.49-0.52
  # under other 250-point fits, 0.180 under FITC-500 and 0.180 under the full GP with the same
  # hyperparameters: 250 inducing inputs keep the horizon from growing (A_T < 0.2).
  sparse: {inducing_points: 500, threshold: 500}
optimizer:
  # Not given by the report: our choices.
  gp_iterations: 300
  policy_iterations: 150
  # A second search from a fresh initialisation, in a second thread, until the first predicted
  # success. Without it seed 0 of benchmarks/tasks/pendubot-random1.yaml stayed for 25 searches
  # in the local optimum that swings the inner link up and lets the outer one spin (predicted
  # A_T 0.874 at every search, the prediction losing the outer angle after ~1.5 s).
  policy_restarts: 1
evaluation:
  rollouts: 1000
  duration: 10.05  # s; not stated: our choice, T_max, the span of Fig. 3.25(b)
  # Fig. 3.25(a) shows four distance classes but the report gives only two edges: 6 cm
  # (success) and l3 = 60 cm (failure). The 10 cm middle edge is our choice, as for the cart-pole.
  distance_bins: [0.06, 0.1, 0.6]
  success_distance: 0.06  # m, Table 3.9: success d <= 6 cm
  failure_distance: 0.6   # m, Table 3.9: failure d > l3
  abort: {}
