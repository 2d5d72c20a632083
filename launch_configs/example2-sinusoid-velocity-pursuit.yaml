# Example 2, Figs. 8-10: the leader's heading is theta0(t) = A sin(2 pi t / T); six robots,
# velocity pursuit. Initial conditions: R0 at the origin heading along +x, followers in
# line behind it, d apart. Each follower's heading is a delayed copy of its leader's (Fig. 10).
name: sinusoid-velocity-pursuit
description: Example 2 (Figs. 8-10) - sinusoid, velocity pursuit
duration_secs: 40
rate_hz: 100
robots: 6
spacing_m: 0.5
seed: 2
transient_secs: 10
initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}
leader: {trajectory: sinusoid, v_mps: 1.0, amplitude_rad: 0.8, period_secs: 10.0}
followers:
  law: velocity_pursuit
  limits: {v_max_mps: 2.0, omega_max_radps: 4.0}
