"""Classical mobility stack with privileged map access: A* planner + path follower."""
