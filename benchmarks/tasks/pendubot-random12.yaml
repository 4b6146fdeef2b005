# Experiment (benchmarks): benchmarks/tasks/pendubot-random1.yaml with twelve random initial rollouts (30.6 s) instead of one.
extends: pendubot-random1.yaml
name: pendubot-random12
random_rollouts:
  # The report does not give the initial experience for the Pendubot. Its totals leave room
  # for 15-31 s: 1 + 30 trials of the horizons Algorithm 2 grows from T_init (23 at 2.55 s,
  # then ~3.2, 4.0, 5.0, 6.2, 7.8, 9.7, 10.05 s, Fig. 3.26) make ~107 s of the 136 s of Table 3.9.
  # Twelve random rollouts of T_init = 30.6 s (benchmarks/tasks/pendubot-random6.yaml: six).
  count: 12
