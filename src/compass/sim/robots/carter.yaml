name: carter
kind: wheeled
description: NVIDIA Nova Carter, differential drive; tracks commands almost perfectly.
height: 0.65
footprint: {shape: box, length: 0.72, width: 0.52}
camera: {height: 0.40, forward: 0.10, pitch_deg: 0.0}
limits: {vx_max: 2.0, vy_max: 0.0, wz_max: 1.5, vx_min: -0.5}
locomotion:
  lag_tau: 0.02
  accel_limit: 6.0
  ang_accel_limit: 8.0
  command_delay_steps: 0
  tracking_noise: 0.01
  can_fall: false
