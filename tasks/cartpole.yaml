# Cart-pole swing-up and balancing with zero-order-hold control.
# Report: section 3.7.1, Table C.1 (parameters) and Table 3.2 (results: 98.3 % success, 1.5 % fail).
# State order [x, dx, dtheta, theta]; theta is measured anticlockwise from hanging down.
# The system, cost, policy and test are Table C.1's. How it learns departs from the report in
# four places, each marked "Departure" below, to learn from less interaction on every seed:
# over 10 fresh seeds, median 99.6 % success after 26.5 s of interaction in all, every seed
# >= 98.3 % (benchmarks/results/cartpole-visited-restarts/; before the restart departure, 20
# seeds: 99.9 %, worst 98.6 %, cartpole-spread-after-success/; the report's settings, which
# tasks/cartpole-report-settings.yaml keeps: 96.8 % after 63.8 s, worst 94.3 %, 10 seeds).
name: cartpole
reproduces: "3.2"    # the report's results table (pilco report of a sweep shows its row)
seed: 0
system:
  kind: cartpole
  m1: 0.5          # kg, mass of the cart (Table C.1; its caption garbles it as "M")
  m2: 0.5          # kg, mass of the pendulum (Table C.1 garbles the symbol as "l")
  l: 0.6           # m
  b: 0.1           # N s/m, cart friction (appendix B.1)
  g: 9.82          # m/s^2
dt: 0.1            # s (Table C.1)
control:
  hold: zero_order
  u_max: [10.0]    # N, u in [-10, 10] N (Table C.1)
initial_state:
  mean: [0.0, 0.0, 0.0, 0.0]                          # pendulum hanging down (Table C.1)
  covariance: {diagonal: [0.01, 0.01, 0.01, 0.01]}    # Sigma_0 = 1e-2 I (Table C.1)
# std per state entry. The report simulates an idealised system without noise; we keep
# a small noise (1 mm, 1 mrad) so the GPs stay well posed. 0.01 (PILCO's software default)
# biases the GP near the upright, where the data barely move: errors in variables, the
# noise in z_t appears in both input and target, so the model learns a mean reversion
# that is not there (cart-pole: d(Delta theta)/d theta 0.164 vs 0.202 true) and the
# learned balance is underdamped (benchmarks/results/cartpole-noise-0.01.md).
measurement_noise: [0.001, 0.001, 0.001, 0.001]
cost:
  kind: saturating
  width: 0.25      # m, 1/a = 0.25 m (section 3.7.1; Table C.1: 1/a^2 = 1/16 m^2, consistent)
  exploration: -0.2  # b (Table C.1)
  target: [0.0, null, null, 3.141592653589793]  # x = 0, theta = pi (Table C.1)
horizon:
  # Departure: Table C.1 grows T from 2.5 s to 6.3 s; here it is 4 s from the first search, as
  # in the reference implementation's cart-pole scenario. The swing-up takes ~1.5 s and a
  # policy trained on 4 s balances for the whole 6.3-s test, so the longer searches bought no
  # success and cost interaction (their trials) and time; the stopping rule can count from the
  # first search (benchmarks/notes/cartpole-data-efficiency.md, "maximum horizon 4 s").
  initial: 4.0     # s
  max: 4.0         # s
  growth: 1.25     # Algorithm 2 line 9 (unused at a fixed horizon)
  grow_below: 0.2  # section 3.7, "small below 0.2"
policy:
  kind: rbf
  basis_functions: 100  # Table C.1
random_rollouts:
  count: 1         # "a single random initial trajectory" (section 3.7.1, Fig. 3.16(a))
  duration: 2.5    # s, Fig. 3.16(a): "policy based on 2.5 s experience"
policy_searches: 12  # PS (Table C.1); the stopping rule ends most runs after 4-7
model:
  # Table C.1 lists no sparse GP (Tables C.2 and C.3 do). The full GP throughout takes the run
  # to ~17 min on 2 cores (the last searches at n = 450-575 points cost ~1 s per value and
  # gradient; benchmarks/results/cartpole-full-gp.md), over the 15-minute budget. Above 400
  # points the model is therefore the FITC sparse GP with 300 inducing inputs (section 3.8.1;
  # PILCO's software uses 300 for the cart-pole), whose objective costs what a 300-point full
  # GP costs. (From 300 points instead, the run got slower: each sparse fit costs ~30 s.)
  sparse: {inducing_points: 300, threshold: 400}
optimizer:
  # Not given by the report: our choices.
  gp_iterations: 300
  # 120 L-BFGS-B iterations per search: with the split start below, 150 took a run to 886-1000 s
  # (over the 15-minute budget); past iteration 100 the late searches improve V by < 1 %.
  policy_iterations: 120
  # A second search from a fresh initialisation, in a second thread, until the first predicted
  # success.
  policy_restarts: 1
  # p(x0) as two Gaussians along theta in the policy search (same mean and covariance): a
  # single moment-matched Gaussian does not see the ~6 % of start states in the tails of
  # p(x0) that the fastest swing-ups drop (91-94 % success on 2 of 5 seeds without the split;
  # benchmarks/results/cartpole-single-start.md and cartpole-split-theta.md).
  start_split: [theta]
  # Departure: once a policy predicts success, the searches train it on p(x0) with 1.5 times its
  # standard deviations (trials and tests keep p(x0)): the last few % of failures are starts in
  # the tails of p(x0). Not from the first search: a wide start from the first search kept one
  # seed in ten from ever finding the swing-up (seed 0: 1.9 % success after 50.5 s).
  start_spread: 1.5
  start_spread_from: predicted_success
  # Departure (restarts): the fresh restart is centred on the states the trials were measured in,
  # and goes on until a search predicts success with the error bar. On one machine seed 1 fell
  # into a spin trap: from search 2 on, the pendulum swung over the top and kept rotating, timed
  # to pass the upright at T (cost at T 0.04 +- 0.04, so the restarts, which stopped at an
  # expected cost below 0.2, stopped), and the run ended at 0.0 %. The model admitted a
  # balancing policy there (V 9.3 against the spin's 23.2), which restarts centred on the
  # hanging start did not find and one centred on the visited states did; the trapped run
  # continued from search 3 with these two settings learned (99.5 % after 30.5 s), and over 10
  # fresh seeds (20-29, chosen before) they gave 99.6 % median success, worst 98.3 %
  # (benchmarks/notes/cartpole-spin-trap.md; benchmarks/results/cartpole-visited-restarts/).
  restart_centres: visited
  restarts_until: predicted_success
# Departure: the report runs all 12 policy searches. The run ends once 3 searches in a row at
# the maximum horizon predicted success and their trials ended within 3 cm (judged from the
# model and the trials only, as on a real system), and the 3 trials test one policy: the later
# searches of the report's schedule traded a working policy for one that exploits the model's
# errors (benchmarks/notes/cartpole-data-efficiency.md, "holding the policy").
stopping:
  successful_trials: 3
  hold_policy: true
evaluation:
  rollouts: 1000   # Algorithm 3
  duration: 6.3    # s; not stated: our choice, T_max, the span of Fig. 3.15
  distance_bins: [0.03, 0.1, 0.6]  # m, Fig. 3.14: 3 cm, 10 cm, 60 cm
  success_distance: 0.03           # m, Table 3.2: success d <= 3 cm
  failure_distance: 0.6            # m, Table 3.2: failure d > l = 0.6 m
  abort: {}
