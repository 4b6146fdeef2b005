# The cart-pole with PEGASUS instead of moment matching (section 3.7.1, "Approximate inference
# algorithm"; Algorithm 4, Ng & Jordan 2000): the policy search evaluates a policy by the mean
# cost of sampled trajectories from scenarios (start states and random numbers) fixed for the
# whole search, instead of the Gaussian long-term prediction (docs/pegasus.md). The report found
# it slow to learn with 10-100 scenarios; no table gives numbers. 100 scenarios:
# pilco sweep tasks/cartpole-pegasus.yaml --set propagation.scenarios=100
extends: cartpole.yaml
name: cartpole-pegasus
reproduces: null   # no table of the report gives its numbers
propagation: {method: pegasus, scenarios: 10}
optimizer:
  # tasks/cartpole.yaml's restarts before its restart departure (session 35): this experiment's
  # benchmark ran with them.
  restart_centres: initial
  restarts_until: cost_below
