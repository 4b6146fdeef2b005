# The shipped tasks/unicycle.yaml as it was until session 6: the report's 10-D learned state
# (all five angles). Kept to reproduce benchmarks/results/unicycle-full-state.md, where 1 of 3
# seeds balanced for 30 s; the shipped task now leaves out phi, psi_w and psi_t.
# Simulator state (12-D) [dtheta, dphi, dpsi_w, dpsi_f, dpsi_t, x, y, theta, phi, psi_w, psi_f,
# psi_t]; the report's learned 10-D state drops the contact point x, y (model.learned_state).
extends: ../../tasks/unicycle.yaml
name: unicycle-full-state
reproduces: null   # an experiment: no row of Table 3.12
model:
  learned_state: [dtheta, dphi, dpsi_w, dpsi_f, dpsi_t, theta, phi, psi_w, psi_f, psi_t]
