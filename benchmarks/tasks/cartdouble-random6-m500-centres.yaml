# Experiment (benchmarks): benchmarks/tasks/cartdouble-random6-m500.yaml with the initial RBF centres
# drawn with footnote 20's variance 0.1 around the mean policy input at x0, instead of from the
# policy input's distribution under p(x0) (variance 0.01, and ~5e-5 for the cosines of the hanging
# links): 200 centres within +-0.1 of each other are nearly the same basis function.
extends: cartdouble-random6-m500.yaml
name: cartdouble-random6-m500-centres
policy:
  centre_variance: 0.1  # footnote 20 of section 3.7
