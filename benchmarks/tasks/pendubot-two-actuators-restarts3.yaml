# Experiment (benchmarks): tasks/pendubot-two-actuators.yaml with three fresh policy restarts per
# search (until the first predicted success) instead of one. The first restart of each search is the
# one the shipped task draws (same stream, first draw), so a seed follows its shipped run until
# one of the two extra starts wins a search.
extends: ../../tasks/pendubot-two-actuators.yaml
name: pendubot-two-actuators-restarts3
reproduces: null   # an experiment: no row of Table 3.10
optimizer:
  policy_restarts: 3
