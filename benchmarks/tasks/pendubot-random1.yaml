# Experiment (benchmarks): the shipped tasks/pendubot.yaml until session 10 -- Table C.2 with one
# random rollout of T_init and 250 inducing inputs above 250 points (results: 0.0-0.1 % success,
# benchmarks/results/pendubot-random1.md).
extends: ../../tasks/pendubot.yaml
name: pendubot-random1
reproduces: null   # an experiment: no row of Table 3.9
random_rollouts:
  # The report does not give the initial experience for the Pendubot: our choice, one rollout of
  # T_init as for the cart-pole.
  count: 1
policy_searches: 30  # PS (Table C.2)
model:
  sparse: {inducing_points: 250, threshold: 250}  # Table C.2: 250; section 3.8.1: above 250
