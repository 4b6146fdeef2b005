# The cart-pole with the quadratic cost instead of the saturating one (section 3.7.1, "Importance
# of the RL Components: Quadratic cost function"; eq. 3.29 with the tip distance of eq. 3.38):
# c(x) = a^2 d^2, the dynamics model and the policy search as in tasks/cartpole.yaml.
# Report: Table 3.7 (97.8 % success, 1.9 % failures, learned after 22.2 s, 6 trials).
extends: cartpole.yaml
name: cartpole-quadratic-cost
reproduces: "3.7"
cost:
  kind: quadratic
  width: 0.25        # m, 1/a as the saturating cost's: "a^2 has theoretically no influence"
  exploration: 0.0   # b = 0: "No exploration was employed" (Table 3.7's text)
