# Experiment (benchmarks): benchmarks/tasks/pendubot-random6-m500.yaml with 40 policy searches
# instead of Table C.2's 30. Its seed 0 swung up from search 23 on, and its policy of search 30
# holds the links of 95 % of the test rollouts up to the end of the 10.05 s, but at a steady
# 6.3-6.7 cm from the target (the inner link 0.1 rad off, held by -0.48 N m), just outside the
# 6 cm of success: the horizon had grown to 54 of the 134 steps only. Its interaction was 98.85 s
# of the 204 s (1.5 x 136 s) the benchmark allows. PS bounds Algorithm 2's loop and nothing
# else, so this task's runs go on from those of pendubot-random6-m500
# (bench_learning.py --continue-from).
extends: ../../tasks/pendubot.yaml
name: pendubot-random6-m500-ps40
reproduces: null   # an experiment: no row of Table 3.9
