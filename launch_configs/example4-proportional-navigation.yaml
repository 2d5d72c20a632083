# Example 4, Figs. 13-14: proportional navigation with K = 1.01 (M = 0.01), five robots.
# The leader weaves (a sinusoid) so the line of sight keeps turning both ways; the
# deviation M (sigma - sigma0) stays far below its 10 degree limit (notes, item 4).
# Initial conditions: R0 at the origin heading along +x, followers in line behind it.
name: proportional-navigation
description: Example 4 (Figs. 13-14) - proportional navigation, K = 1.01
duration_secs: 60
rate_hz: 100
robots: 5
spacing_m: 0.5
seed: 4
transient_secs: 10
initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}
leader: {trajectory: sinusoid, v_mps: 1.0, amplitude_rad: 1.2, period_secs: 16.0}
followers:
  law: proportional_navigation
  k: 1.01
  limits: {v_max_mps: 2.0, omega_max_radps: 4.0}
