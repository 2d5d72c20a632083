# Example 5, Fig. 15: "a relatively complex path" of lines and arcs of different radii,
# twelve robots, velocity pursuit. The path is 56.6 m long at 1 m/s; the leader stops at
# its end and the convoy comes to rest behind it. Initial conditions: R0 at the origin
# heading along +x, followers in line behind it, d apart.
name: complex-path
description: Example 5 (Fig. 15) - lines and arcs, 12 robots, velocity pursuit
duration_secs: 70
rate_hz: 100
robots: 12
spacing_m: 0.5
seed: 5
transient_secs: 5
initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}
leader:
  trajectory: segments
  v_mps: 1.0
  segments:
    - {line_m: 6.0}
    - {arc_radius_m: 3.0, arc_angle_rad: 1.5707963}
    - {line_m: 4.0}
    - {arc_radius_m: 2.0, arc_angle_rad: -3.1415927}
    - {line_m: 3.0}
    - {arc_radius_m: 4.0, arc_angle_rad: 2.3561945}
    - {line_m: 5.0}
    - {arc_radius_m: 2.5, arc_angle_rad: 1.5707963}
    - {line_m: 6.0}
followers:
  law: velocity_pursuit
  limits: {v_max_mps: 2.0, omega_max_radps: 4.0, accel_max_mps2: 5.0}
