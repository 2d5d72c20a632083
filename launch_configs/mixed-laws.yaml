# A mixed convoy (end of section V): each follower may use its own law. Six robots
# behind a weaving leader: velocity pursuit, deviated pursuit, proportional navigation,
# a deviated pursuit with a noisy bearing and the Kalman filter, and velocity pursuit
# without feedback (the paper's pure law). Initial conditions: R0 at the origin heading
# along +x, followers in line behind it, d apart.
name: mixed-laws
description: Mixed-law convoy - VP, DP, PN, filtered DP, pure VP
duration_secs: 40
rate_hz: 100
robots: 6
spacing_m: 0.5
seed: 11
transient_secs: 10
initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}
leader: {trajectory: sinusoid, v_mps: 0.8, amplitude_rad: 0.6, period_secs: 15.0}
followers:
  law: velocity_pursuit
  limits: {v_max_mps: 2.0, omega_max_radps: 4.0}
  overrides:
    - {robot: 2, law: deviated_pursuit, alpha_rad: -0.05}
    - {robot: 3, law: proportional_navigation, k: 1.02}
    - robot: 4
      law: deviated_pursuit
      alpha_rad: 0.05
      noise: {los: random, los_std_rad: 0.05}
      filter: {enabled: true}
    - {robot: 5, gains: {k_theta_per_s: 0.0, k_r_per_s: 0.0}}
