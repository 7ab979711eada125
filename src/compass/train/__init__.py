"""Training loops: imitation learning, residual RL, distillation."""
