# Example 6, Fig. 16: the spiral of Example 3 under velocity pursuit, twelve robots.
# With 11 followers 0.4 m apart the convoy fits the initial 2 m circle
# (c0^2 - 11 d^2 > 0). Initial conditions: R0 at the origin heading along +x,
# followers in line behind it, d apart.
name: spiral-velocity-pursuit
description: Example 6 (Fig. 16) - spiral, 12 robots, velocity pursuit
duration_secs: 60
rate_hz: 100
robots: 12
spacing_m: 0.4
seed: 6
transient_secs: 10
initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}
leader: {trajectory: spiral, v_mps: 1.0, curvature_per_m: 0.5, curvature_rate_per_s: -0.02}
followers:
  law: velocity_pursuit
  limits: {v_max_mps: 2.0, omega_max_radps: 4.0}
