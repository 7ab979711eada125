name: h1
kind: humanoid
description: Unitree H1 (1.8 m); laggy gait, sways, falls on hard stops and fast turns.
height: 1.80
footprint: {shape: box, length: 0.22, width: 0.57}  # Unitree: 570 mm wide, 220 mm thick
camera: {height: 1.60, forward: 0.15, pitch_deg: 10.0}
limits: {vx_max: 1.0, vy_max: 0.5, wz_max: 1.0, vx_min: -0.3}
locomotion:
  lag_tau: 0.4
  accel_limit: 1.5
  ang_accel_limit: 3.0
  command_delay_steps: 1
  tracking_noise: 0.08
  gait_frequency: 1.8
  bob_amplitude: 0.03
  sway_amplitude: 0.04
  yaw_wobble: 0.04
  can_fall: true
  max_brake_decel: 1.8
  max_lateral_accel: 1.0
  max_centripetal: 0.9
