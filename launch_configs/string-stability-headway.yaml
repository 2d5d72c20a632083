# A convoy that is string stable by design: velocity pursuit with a time
# headway of 0.5 s, 16 robots starting in line at rest 0.5 m apart behind a
# leader on a 50 m circle at 1 m/s, with 30 ms of one-way delay. Each gap
# opens to d + h*v = 1 m as the convoy gets going, and every follower's
# spacing error is smaller than its predecessor's. The metrics count the
# whole run (transient_secs: 0): the start is the disturbance.
#
# The same file at the paper's constant distance amplifies instead:
#   convoy sweep launch_configs/string-stability-headway.yaml \
#     --set followers.spacing_policy=constant_distance,time_headway --out out/ss
# README's "String stability" runs it with 100 robots (--set robots=100).
name: string-stability-headway
description: 16 robots, velocity pursuit, time headway 0.5 s, 50 m circle, 30 ms delay
duration_secs: 80
rate_hz: 100
robots: 16
spacing_m: 0.5
seed: 1
transient_secs: 0
initial: {x_m: 0.0, y_m: 0.0, theta_rad: 0.0}
leader: {trajectory: circle, v_mps: 1.0, omega_radps: 0.02}
followers:
  law: velocity_pursuit
  spacing_policy: time_headway
  headway_secs: 0.5
  gains: {k_theta_per_s: 1.0, k_r_per_s: 1.0}
network:
  latency_secs: 0.03
