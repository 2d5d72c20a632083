# Example 1, Fig. 6: the same circle, the followers use deviated pursuit with the
# paper's alpha = 0.13 rad. For a clockwise circle of radius c0 = d / (2 sin alpha)
# this is the lag pursuit of notes, item 2: every follower stays on the leader's
# circle, radius 1.9285 m. Initial conditions as in the velocity-pursuit file.
name: circle-deviated-pursuit
description: Example 1 (Fig. 6) - circle, deviated pursuit, path corrected
duration_secs: 60
rate_hz: 100
robots: 6
spacing_m: 0.5
seed: 1
transient_secs: 30
initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}
leader: {trajectory: circle, v_mps: 1.0, omega_radps: -0.518534}
followers:
  law: deviated_pursuit
  alpha_rad: 0.13
  gains: {k_theta_per_s: 1.0, k_r_per_s: 1.0}
  limits: {v_max_mps: 2.0, omega_max_radps: 4.0}
