# tasks/cartpole-deterministic-model.yaml under the report's schedule (tasks/cartpole-report-
# settings.yaml: Table C.1's horizon grown 2.5 -> 6.3 s, all 12 searches, no start spread, no
# stopping rule), the setting of the report's experiment, which found the deterministic model to
# fail. Under the shipped cart-pole's schedule it learned (benchmarks/notes/cartpole-deterministic-model.md).
extends: ../../tasks/cartpole-report-settings.yaml
name: cartpole-deterministic-model-report-settings
reproduces: null
model:
  predictive_variance: zero
