# Example 7, Figs. 17-18: a two-robot convoy whose bearing sensor is noisy,
# sigma_M = sigma + n(t) (75), with n white Gaussian noise of 0.1 rad (seeded).
# The leader weaves gently. Initial conditions: R0 at the origin heading along +x,
# R1 d behind it. This is example7-noise-random.yaml with the leader filter on.
name: noise-random-filtered
description: Example 7 - random noise on the line-of-sight angle, Kalman filter on
duration_secs: 60
rate_hz: 100
robots: 2
spacing_m: 0.5
seed: 7
transient_secs: 5
initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}
leader: {trajectory: sinusoid, v_mps: 1.0, amplitude_rad: 0.5, period_secs: 20.0}
followers:
  law: velocity_pursuit
  noise: {los: random, los_std_rad: 0.1}
  filter: {enabled: true}
