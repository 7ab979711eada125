name: digit
kind: humanoid
description: Agility Digit (held out of training); slowest response of the set.
height: 1.60
footprint: {shape: circle, radius: 0.30}
camera: {height: 1.00, forward: 0.06, pitch_deg: 10.0}
limits: {vx_max: 0.8, vy_max: 0.3, wz_max: 0.8, vx_min: -0.3}
locomotion:
  lag_tau: 0.5
  accel_limit: 1.2
  ang_accel_limit: 2.5
  command_delay_steps: 2
  tracking_noise: 0.08
  gait_frequency: 1.6
  bob_amplitude: 0.03
  sway_amplitude: 0.04
  yaw_wobble: 0.05
  can_fall: true
  max_brake_decel: 1.5
  max_lateral_accel: 0.8
  max_centripetal: 0.7
