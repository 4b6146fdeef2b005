# The shipped tasks/cartdouble.yaml since session 18 differs from this task only in its name and
# goes on from its runs.
# Experiment (benchmarks): benchmarks/tasks/cartdouble-random6-m500-centres.yaml with three fresh
# policy restarts per search (until a search first predicts success). That task's seed 0 kept the
# whip of its first search for all 25 (benchmarks/notes/cartdouble-random1.md, session 16). Under its
# first model, 8 fresh starts of 150 iterations (benchmarks/diagnose_search.py, seeds 0 and 1)
# end at 36.08-36.53, six of them in the same whip (lowest predicted cost 0.73-0.78 at step 11-12),
# but one at 35.29 (below the search's own 36.33), lowest 0.36 at step 19 (simulated: 0.21 at
# step 19): a slower swing-up, as in the report's Fig. 3.30. Restarts let the first searches pick
# such an optimum; later a fresh start no longer wins (search 22: 35.7 against the warm 31.7).
# Runs the searches in two threads: give the process both cores.
extends: ../../tasks/cartdouble.yaml
name: cartdouble-random6-m500-centres-restarts3
reproduces: null   # an experiment: no row of Table 3.11
optimizer:
  restart_patience: null  # restarts until the first predicted success (the shipped task: 3)
