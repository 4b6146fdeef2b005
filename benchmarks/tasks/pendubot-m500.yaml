# Experiment (benchmarks): benchmarks/tasks/pendubot-random1.yaml with 500 inducing inputs.
extends: pendubot-random1.yaml
name: pendubot-m500
model:
  # Experiment: 500 inducing inputs instead of Table C.2's 250. With seed 0's final data (1,020
  # points) the FITC model with 250 inducing inputs predicted state stds 2-5x those of the full
  # GP (which match the simulator's spread), hiding a swing-up the real system nearly achieved
  # (benchmarks/notes/pendubot-random1.md).
  sparse: {inducing_points: 500, threshold: 500}
