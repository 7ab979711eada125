"""Names the exported models and the runtime share (no torch here: the runtime needs none).

The ONNX step interface (``compass.policies.steps`` writes it, ``compass.runtime.Navigator``
reads it): its format tag, input and output names, and the route layout.
"""

FORMAT = "compass-nav/onnx-1"
"""The ``format`` of an exported model's ``compass`` metadata."""
STEP_INPUTS = ("rgb", "speed", "route", "route_mask", "goal_heading", "prev_action", "h", "z")
"""Inputs of every exported step (a generalist adds ``embedding``)."""
STEP_OUTPUTS = ("action", "h_out", "z_out")
ROUTE_SEGMENTS = 10
"""Route segments the policy sees."""
SEGMENT_LENGTH_M = 1.0
CONTROL_HZ = 10.0
