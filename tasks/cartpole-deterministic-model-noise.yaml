# The deterministic model of tasks/cartpole-deterministic-model.yaml "healed" by a constant noise
# term on its predictive variance (section 3.7.1): the report found that it learns, "a bit
# longer" than with the GP's own variance, and that "the right order of magnitude has to be
# found and depends on the task". It gives no value; ours is below.
extends: cartpole-deterministic-model.yaml
name: cartpole-deterministic-model-noise
model:
  # Per 0.1 s step, for [x, dx, dtheta, theta]: standard deviations of 1 cm, 0.1 m/s, 0.3 rad/s
  # and 0.03 rad, about a tenth of the largest change of each entry in one step (our choice).
  added_variance: [1.0e-4, 1.0e-2, 9.0e-2, 9.0e-4]
