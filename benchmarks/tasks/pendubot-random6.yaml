# Experiment (benchmarks): benchmarks/tasks/pendubot-random1.yaml with six random initial rollouts (15.3 s) instead of one.
extends: pendubot-random1.yaml
name: pendubot-random6
random_rollouts:
  # The report does not give the initial experience for the Pendubot. Its totals leave room
  # for 15-31 s: learned after 85.8 s (Table 3.9) with the first swing-up after 23 searches and
  # solved after 26 (Fig. 3.26) leaves ~15 s beside the trials; 1 + 30 trials of the horizons
  # Algorithm 2 grows from T_init make ~107 s of the 136 s of interaction. Six random rollouts of
  # T_init = 15.3 s (benchmarks/tasks/pendubot-random12.yaml: twelve).
  count: 6
