# Example 1, Fig. 5: the leader drives a circle, the followers use velocity pursuit.
# Initial conditions (the paper gives none): R0 at the origin heading along +x, the
# followers in line behind it, d apart, pointing at their leaders, so that (30) holds.
# The circle is clockwise with radius c0 = d / (2 sin 0.13) = 1.9285 m, the one that
# deviated pursuit with the paper's alpha = 0.13 rad corrects exactly (example1-circle-
# deviated-pursuit.yaml). Under velocity pursuit follower i settles on the smaller
# circle sqrt(c0^2 - i d^2) (notes, item 1): 1.8626, 1.7942, 1.7231, 1.6490, 1.5714 m.
name: circle-velocity-pursuit
description: Example 1 (Fig. 5) - circle, velocity pursuit
duration_secs: 60
rate_hz: 100
robots: 6
spacing_m: 0.5
seed: 1
transient_secs: 30
initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}
leader: {trajectory: circle, v_mps: 1.0, omega_radps: -0.518534}
followers:
  law: velocity_pursuit
  gains: {k_theta_per_s: 1.0, k_r_per_s: 1.0}
  limits: {v_max_mps: 2.0, omega_max_radps: 4.0}
