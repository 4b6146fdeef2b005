# Experiment (benchmarks): benchmarks/tasks/pendubot-random1.yaml with exploration b = -0.5.
extends: pendubot-random1.yaml
name: pendubot-explore
cost:
  # Experiment: b = -0.5 instead of Table C.2's -0.1 (the report's range for b is [-0.5, 0],
  # section 4): does more exploration vary the trials enough to leave the whip optimum?
  exploration: -0.5
