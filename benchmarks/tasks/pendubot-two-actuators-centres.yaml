# Experiment (benchmarks): tasks/pendubot-two-actuators.yaml with the initial RBF centres drawn
# with footnote 20's variance 0.1 (policy.centre_variance) instead of the policy input's
# distribution under p(x0) (variance 0.01; 5e-5 for the cosines of the hanging links).
extends: ../../tasks/pendubot-two-actuators.yaml
name: pendubot-two-actuators-centres
reproduces: null   # an experiment: no row of Table 3.10
policy:
  centre_variance: 0.1  # footnote 20 of section 3.7
