name: g1
kind: humanoid
description: Unitree G1 (1.32 m); fits under 1.45 m rack shelves, laggy gait, can fall.
height: 1.32
footprint: {shape: box, length: 0.20, width: 0.45}  # Unitree: 450 mm wide, 200 mm thick
camera: {height: 1.20, forward: 0.10, pitch_deg: 10.0}
limits: {vx_max: 0.8, vy_max: 0.4, wz_max: 1.0, vx_min: -0.3}
locomotion:
  lag_tau: 0.3
  accel_limit: 1.5
  ang_accel_limit: 3.0
  command_delay_steps: 1
  tracking_noise: 0.08
  gait_frequency: 2.0
  bob_amplitude: 0.025
  sway_amplitude: 0.03
  yaw_wobble: 0.04
  can_fall: true
  max_brake_decel: 1.8
  max_lateral_accel: 1.0
  max_centripetal: 0.8
