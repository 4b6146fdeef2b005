# Experiment (benchmarks): benchmarks/tasks/pendubot-random1.yaml with the RBF network's noise std 1 instead of 0.01.
extends: pendubot-random1.yaml
name: pendubot-policy-noise1
policy:
  # Experiment: footnote 20 samples the policy's log-hyperparameters from N(0, 0.01), i.e.
  # signal and noise std ~1. A noise std of 1 smooths the network (beta = (K + I)^-1 y): does a
  # calmer first policy keep the early trials from spinning the outer link
  # (benchmarks/notes/pendubot-random1.md)? On seed 0's final model it made no difference (30.9-31.7).
  noise_std: 1.0
