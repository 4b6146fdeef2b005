# Experiment (benchmarks): tasks/pendubot-two-actuators.yaml with six random initial rollouts (15 s) instead of one.
extends: ../../tasks/pendubot-two-actuators.yaml
name: pendubot-two-actuators-random6
reproduces: null   # an experiment: no row of Table 3.10
random_rollouts:
  # Not given. Six rollouts of T_init (15 s), as benchmarks/tasks/pendubot-random6.yaml. Table
  # 3.10 (learned after 40 s and 10 trials) does not decide it: 10 trials of 2.5 s plus 15 s of
  # random experience fit it, and so does one random trial with the horizon grown from trial 6.
  count: 6
