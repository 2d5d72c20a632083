# Example 3, Figs. 11-12: the leader spirals outwards (curvature 0.5 1/m decaying at
# 2 %/s, so the radius grows from 2 m to 6.6 m in 60 s); the followers use deviated
# pursuit. alpha = -0.1 rad = -asin(d / 2c) at c = 2 m, a lag pursuit for this
# counter-clockwise turn, which pulls the followers out onto the leader's path.
# Initial conditions: R0 at the origin heading along +x, followers in line behind it.
name: spiral-deviated-pursuit
description: Example 3 (Figs. 11-12) - spiral, deviated pursuit
duration_secs: 60
rate_hz: 100
robots: 6
spacing_m: 0.4
seed: 3
transient_secs: 10
initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}
leader: {trajectory: spiral, v_mps: 1.0, curvature_per_m: 0.5, curvature_rate_per_s: -0.02}
followers:
  law: deviated_pursuit
  alpha_rad: -0.1
  limits: {v_max_mps: 2.0, omega_max_radps: 4.0}
