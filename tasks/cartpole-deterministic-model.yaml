# The cart-pole with a deterministic dynamics model (section 3.7.1, "Importance of the RL
# Components: Deterministic model"): the GP trained as always, its predictive variance set to
# zero, the report's "non-parametric RBF network". The long-term prediction still propagates the
# uncertainty of the inputs (the start distribution), but the model never says it does not know.
# The report found that it fails: the policy keeps the pendulum down. No table gives numbers.
extends: cartpole.yaml
name: cartpole-deterministic-model
reproduces: null   # no table of the report gives its numbers
model:
  predictive_variance: zero
optimizer:
  # tasks/cartpole.yaml's restarts before its restart departure (session 35): this experiment's
  # benchmark ran with them.
  restart_centres: initial
  restarts_until: cost_below
