# Experiment (benchmarks): benchmarks/tasks/pendubot-random1.yaml with six random initial rollouts (15.3 s) instead of one
# and a sparse GP of 500 inducing inputs (full GP up to 500 points) instead of 250.
extends: ../../tasks/pendubot.yaml
name: pendubot-random6-m500
reproduces: null   # an experiment: no row of Table 3.9
policy_searches: 30  # PS (Table C.2)
