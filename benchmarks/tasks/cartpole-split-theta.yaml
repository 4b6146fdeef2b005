# Experiment (benchmarks): tasks/cartpole-report-settings.yaml (the report's learning settings)
# with p(x0) split along theta in the policy search (optimizer.start_split).
extends: ../../tasks/cartpole-report-settings.yaml
name: cartpole-split-theta
reproduces: null   # an experiment: no row of Table 3.2
optimizer:
  policy_iterations: 150  # tasks/cartpole.yaml: 120, for the run time (its comment says why)
