"""Neural networks: world model + base policy, residual actor-critic, generalist."""
