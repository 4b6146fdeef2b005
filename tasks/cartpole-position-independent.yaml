# The position-independent cart-pole controller (section 3.7.1, "Position-independent Controller";
# Table 3.4, Figures 3.19-3.20): the cart starts anywhere in about [-4.5, 4.5] m, and the policy has
# 200 basis functions; "the basic setup was equivalent to the setup for the zero-order-hold
# controller" (tasks/cartpole.yaml).
# Learning uses the report's continuation: "Initially, a controller was learned for a fairly peaked
# initial state distribution with Sigma_0 = 1e-2 I. When success was predicted, the initial state
# distribution was broadened and learning was continued" from the policy found.
# Evaluate on the wide distribution (pilco evaluate RUN) and on the narrow one (--start narrow):
# the report gives 95.5 % success, 4.4 % failures on the wide one and 0 % failures on the narrow.
extends: cartpole.yaml
name: cartpole-position-independent
reproduces: "3.4"
initial_state:
  # Table 3.4: Sigma_0 = diag([5, 1e-2, 1e-2, 1e-2]); 2 sqrt(5) = 4.47 m, so about 95 % of the
  # cart positions lie in [-4.5, 4.5] m.
  covariance: {diagonal: [5.0, 0.01, 0.01, 0.01]}
  continuation:
    - name: narrow
      covariance: {diagonal: [0.01, 0.01, 0.01, 0.01]}
policy:
  basis_functions: 200
optimizer:
  # tasks/cartpole.yaml's restarts before its restart departure (session 35): this experiment's
  # benchmark ran with them.
  restart_centres: initial
  restarts_until: cost_below
