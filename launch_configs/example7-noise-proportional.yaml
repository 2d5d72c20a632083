# Example 7, Fig. 19: the bearing noise is proportional to the angle itself,
# n = sigma / 3 (a bias a filter cannot remove). The leader weaves around +x, so
# sigma stays well inside (-pi, pi] and n never jumps at the wrap.
# Initial conditions: R0 at the origin heading along +x, R1 d behind it.
name: noise-proportional
description: Example 7 (Fig. 19) - proportional noise n = sigma/3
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
  noise: {los: proportional, los_factor: 0.3333333333}
