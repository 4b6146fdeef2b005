# The cart-pole with the quadratic cost instead of the saturating one (section 3.7.1, "Importance
# of the RL Components: Quadratic cost function"; eq. 3.29 with the tip distance of eq. 3.38):
# c(x) = a^2 d^2, the dynamics model and the policy search as in the report's own schedule.
# Report: Table 3.7 (97.8 % success, 1.9 % failures, learned after 22.2 s, 6 trials).
#
# It extends tasks/cartpole-report-settings.yaml (T growing 2.5 -> 6.3 s, all 12 searches, no
# start spread, no stopping rule), the schedule of the report's experiment, not tasks/cartpole.yaml:
# the shipped cart-pole's fixed 4-s horizon, spread and stopping rule were tuned for the
# saturating cost, and with them the quadratic cost learned on neither of two seeds (0.0 % and
# 0.5 % success after 12 searches; the tip held 20-30 cm from the target: a 4-s horizon leaves ~1 s
# of balancing after the quadratic cost's slower swing-up, and the stopping rule and the spread
# never engage because the expected quadratic cost at T stayed above 0.2;
# benchmarks/notes/cartpole-quadratic-cost.md).
extends: cartpole-report-settings.yaml
name: cartpole-quadratic-cost
reproduces: "3.7"
cost:
  kind: quadratic
  width: 0.25        # m, 1/a as the saturating cost's: "a^2 has theoretically no influence"
  exploration: 0.0   # b = 0: "No exploration was employed" (Table 3.7's text)
