# tasks/cartpole-position-independent.yaml with the policy search's p(x0) split along the cart
# position into 8 components (optimizer.start_split_components), instead of the shipped
# cart-pole's two along theta: issue 34, item 2. With one Gaussian over cart positions of
# standard deviation 2.24 m, four seeds in five settled on a policy predicted to swing up above
# every start position that on the system does not swing up at all; each of the 8 components
# has 1/8 of the variance (std 0.79 m), so the prediction sees what the policy does across the
# track (benchmarks/notes/cartpole-position-independent.md). An evaluation costs 4 times the
# shipped task's (8 components against 2).
extends: ../../tasks/cartpole-position-independent.yaml
name: cartpole-position-independent-split8
reproduces: "3.4"
optimizer:
  start_split: [x]
  start_split_components: 8
