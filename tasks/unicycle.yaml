# Robotic unicycle: balance it with a linear policy on both torques, zero-order-hold control.
# Report: section 3.7.4, Table C.4 (parameters), Table 3.12 (results: 93.2 % success, 6.8 %
# falls); equations, constants and task details in docs/unicycle.md.
# Simulator state (12-D) [dtheta, dphi, dpsi_w, dpsi_f, dpsi_t, x, y, theta, phi, psi_w, psi_f,
# psi_t]; the report's learned 10-D state drops the contact point x, y; ours also drops phi,
# psi_w and psi_t (model.learned_state, below).
name: unicycle
reproduces: "3.12"    # the report's results table (pilco report of a sweep shows its row)
seed: 0
system:
  kind: unicycle
  mt: 10.0         # kg, turntable (Table C.4)
  mw: 1.0          # kg, wheel
  mf: 23.5         # kg, frame
  rw: 0.225        # m, wheel radius (notes; Table C.4 rounds it to 0.22 m)
  rf: 0.54         # m, frame length
  rt: 0.27         # m, turntable offset above the frame (notes)
  Cw: 0.0484       # kg m^2 (notes)
  Aw: 0.0242
  Cf: 0.8292
  Bf: 0.4608
  Af: 0.4248
  Ct: 0.2
  At: 1.3
  g: 9.82          # m/s^2
dt: 0.05           # s (Table C.4)
control:
  hold: zero_order
  u_max: [10.0, 50.0]  # N m, turntable u_t in [-10, 10], wheel u_w in [-50, 50] (Table C.4)
initial_state:
  # mu_0 = 0, Sigma_0 = 0.25^2 I (Table C.4, section 3.7.4). The report's distribution is over
  # its 10-D state; x, y, phi, psi_w and psi_t enter neither the dynamics nor the cost nor our
  # learned state, so their variance only shifts where the unicycle starts and where it heads.
  mean: [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
  covariance:
    diagonal: [0.0625, 0.0625, 0.0625, 0.0625, 0.0625, 0.0625,
               0.0625, 0.0625, 0.0625, 0.0625, 0.0625, 0.0625]
# std per state entry. The report simulates an idealised system without noise; we keep
# a small noise (1 mm, 1 mrad) so the GPs stay well posed. 0.01 (PILCO's software default)
# biases the GP near the upright, where the data barely move: errors in variables, the
# noise in z_t appears in both input and target, so the model learns a mean reversion
# that is not there (cart-pole: d(Delta theta)/d theta 0.164 vs 0.202 true) and the
# learned balance is underdamped (benchmarks/results/cartpole-noise-0.01.md).
measurement_noise: [0.001, 0.001, 0.001, 0.001, 0.001, 0.001,
                    0.001, 0.001, 0.001, 0.001, 0.001, 0.001]
cost:
  # Saturating cost on the height deficit of the frame's top d (eq. 3.47), 1/a = 0.1 m
  # (Table C.4: 1/a^2 = 1/100 m^2, consistent), b = 0.
  kind: saturating
  width: 0.1
  exploration: 0.0
  # theta = 0 and psi_f = 0 (Table C.4: [*, *, *, *, *, 2 k1 pi, *, *, 2 k2 pi, *]).
  target: [null, null, null, null, null, null, null, 0.0, null, null, 0.0, null]
horizon:
  initial: 1.0     # s, T_init = 20 steps (Table C.4)
  max: 10.0        # s, T_max = 200 steps (Table C.4)
  growth: 1.25
  grow_below: 0.2
policy:
  kind: linear     # eq. 3.9 (section 3.7.4)
random_rollouts:
  # 15 random trajectories (section 3.7.4), "typically short since the unicycle quickly fell
  # over"; their length cap is not given: our choice, T_init.
  count: 15
  duration: 1.0
policy_searches: 11  # PS (Table C.4)
model:
  # Departure from section 3.7.4: the report's learned state is 10-D (all five angles, as sines
  # and cosines); we leave out the heading phi, the wheel angle psi_w and the turntable angle
  # psi_t, as the report leaves out the contact point: no equation of motion depends on them
  # (docs/unicycle.md: only their rates enter), nor does the cost (theta, psi_f), so the
  # 7-D state is Markov and a policy gains nothing from them. With them, the linear policy's
  # torque depended on sin/cos of angles that grow without bound while the unicycle rolls and
  # turns, and 2 of 3 seeds fell 15-30 s into the test rollouts
  # (benchmarks/results/unicycle-full-state.md, benchmarks/tasks/unicycle-full-state.yaml).
  learned_state: [dtheta, dphi, dpsi_w, dpsi_f, dpsi_t, theta, psi_f]
  # Not given: 32.85 s of experience (Table 3.12) is 657 points, so the section 3.8.1 rule
  # (sparse above 250) applies; 250 inducing points is our choice.
  sparse: {inducing_points: 250, threshold: 250}
optimizer:
  # Not given by the report: our choices.
  gp_iterations: 300
  # The linear policy has 22 parameters: with 150 iterations the first three searches of seed 0
  # were within 1 % of their final objective after 80 (4.87 / 1.166 / 1.249 vs 4.82 / 1.159 /
  # 1.246), and one evaluation costs ~20x the cart-pole's (17 GP inputs, 10 targets).
  policy_iterations: 80
  policy_restarts: 0
evaluation:
  rollouts: 1000   # "1,000 independent runs of 30 s length" from N(0, 0.25^2 I)
  duration: 30.0
  # Fig. 3.35 has four classes; the text names 10 cm and 50 cm. The 3 cm first edge is our
  # choice, as for the cart-pole.
  distance_bins: [0.03, 0.1, 0.5]
  # Success means balanced to the end, failure means a fall (Table 3.12: 93.2 % + 6.8 % = 100 %).
  success_distance: null
  failure_distance: null
  abort:           # a fall: |theta| or |psi_f| > pi/3 (section 3.7.4)
    theta: 1.0471975511965976
    psi_f: 1.0471975511965976
