# The convoy docker/docker-compose.yml runs: Example 1's circle with velocity
# pursuit, R0 and four followers (one container each). Under velocity pursuit
# follower i settles on the circle sqrt(c0^2 - i d^2), c0 = 1.9285 m:
# 1.8626, 1.7942, 1.7231, 1.6490 m. It runs until the containers stop.
name: compose-circle
description: Example 1 circle, velocity pursuit, R0 and four followers in containers
duration_secs: 60
rate_hz: 100
robots: 5
spacing_m: 0.5
seed: 1
transient_secs: 30
initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}
leader: {trajectory: circle, v_mps: 1.0, omega_radps: -0.518534}
followers:
  law: velocity_pursuit
  gains: {k_theta_per_s: 1.0, k_r_per_s: 1.0}
  limits: {v_max_mps: 2.0, omega_max_radps: 4.0}
