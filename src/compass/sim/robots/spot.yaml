name: spot
kind: quadruped
description: Boston Dynamics Spot; quick response, trot bob, falls on violent manoeuvres.
height: 0.70
footprint: {shape: box, length: 1.10, width: 0.50}
camera: {height: 0.85, forward: 0.45, pitch_deg: 5.0}
limits: {vx_max: 1.6, vy_max: 0.5, wz_max: 1.5, vx_min: -0.5}
locomotion:
  lag_tau: 0.2
  accel_limit: 2.5
  ang_accel_limit: 4.0
  command_delay_steps: 1
  tracking_noise: 0.05
  gait_frequency: 2.5
  bob_amplitude: 0.015
  sway_amplitude: 0.01
  yaw_wobble: 0.02
  can_fall: true
  max_brake_decel: 4.0
  max_lateral_accel: 2.0
  max_centripetal: 1.8
