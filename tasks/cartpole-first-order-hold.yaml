# Cart-pole swing-up and balancing with first-order-hold control (the state augmented by u_{t-1}).
# Report: section 3.7.1 "First-order-hold Control": "the same parameter setup as for the
# zero-order-hold controller was used (see Appendix C.1)"; results in Table 3.3 (91.8 % success,
# 7.6 % failures). Everything but the hold is tasks/cartpole.yaml's.
extends: cartpole.yaml
name: cartpole-first-order-hold
reproduces: "3.3"    # the report's results table (pilco report of a sweep shows its row)
control:
  hold: first_order  # eq. 3.39
optimizer:
  # tasks/cartpole.yaml's restarts before its restart departure (session 35): this experiment's
  # benchmark ran with them.
  restart_centres: initial
  restarts_until: cost_below
