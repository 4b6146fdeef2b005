# The report's hardware cart-pole (section 3.7.1, "Hardware Experiment"), simulated: Table 3.5's
# pendulum and cart, sampled at 10 Hz, with the cost width and the horizon the report derived from
# the pendulum's length. Train it directly, or serve it as a rig for cartpole-hardware-socket.yaml:
#   pilco serve-system tasks/cartpole-hardware.yaml --port 50007
# The report gives neither the rig's sensor noise nor its actuation delay; what a real rig has is
# assumed below (measurement_noise, control.delay), for training here and for the server alike.
# Report: Table 3.6 (learned after 17.5 s of interaction, 7 trials: 2 random + 5 with the policy).
name: cartpole-hardware
reproduces: "3.6"
seed: 0
system:
  kind: cartpole
  m1: 0.7          # kg, mass of the cart (Table 3.5, "M")
  m2: 0.325        # kg, mass of the pendulum (Table 3.5)
  l: 0.125         # m, length of the pendulum (Table 3.5)
  b: 0.1           # N s/m: not given by the report, our choice (the simulated cart-pole's)
  g: 9.82
dt: 0.1            # s: 10 Hz, "about seven times faster than the characteristic frequency"
control:
  hold: zero_order  # "The zero-order-hold control signal u(tau)"
  u_max: [10.0]    # N, "the torque motor limits implied force constraints of u in [-10, 10] N"
  # Assumed: each force reaches the cart 10 ms after its measurement (sensor read-out, the
  # computation of the action, amplifier and motor), a tenth of the interval.
  delay: 0.01      # s
initial_state:
  mean: [0.0, 0.0, 0.0, 0.0]
  covariance: {diagonal: [0.01, 0.01, 0.01, 0.01]}   # Sigma_0 = 1e-2 I (Table 3.6)
# std per state entry [x, dx, dtheta, theta]. "Very accurate, almost noise free" (the report);
# assumed: encoders with ~1 mm and ~1 mrad of noise on the positions and velocities from
# differenced, filtered encoder counts, ten times noisier (1 cm/s, 0.01 rad/s).
measurement_noise: [0.001, 0.01, 0.01, 0.001]
cost:
  kind: saturating
  width: 0.07      # m, "1/a ~ 0.07 m"
  target: [0.0, null, null, 3.141592653589793]
horizon:
  initial: 2.5     # s, "T_init = 2.5 s = T_max": no growing horizon
  max: 2.5
policy:
  kind: rbf
  basis_functions: 100  # not given for the hardware: the simulated cart-pole's (Table C.1)
random_rollouts:
  count: 2         # "initialized with two trials of length T = 2.5 s each"
  duration: 2.5
policy_searches: 10  # the report needed 5 (7 trials in all); 10 leaves room
model: {}
optimizer:
  # 300, not the simulated cart-pole's 120: on a diagnostic seed (100, in no benchmark) every
  # search of 120 iterations ended on a plateau (predicted V 21-22 of 25, the pendulum swung up
  # and lost); 300 iterations from that search's policy found the balance (V 5.9, simulated 7.1).
  # The pendulum is fast for 10 Hz (its rate changes by up to ~12 rad/s in one step), and the
  # search needs the extra iterations to get off the plateau.
  policy_iterations: 300
  start_split: [theta]
evaluation:
  rollouts: 1000
  duration: 2.5
  distance_bins: [0.02, 0.05, 0.125]
  success_distance: 0.02   # m: our choice, the 3 cm of Table 3.2 scaled to l = 0.125 m
  failure_distance: 0.125  # m: farther than the pendulum's length
  abort: {}
