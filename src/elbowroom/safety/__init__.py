"""The safety volume and the arm angles that keep it clear.

- :mod:`~elbowroom.safety.geometry`: closest points of points and segments;
- :mod:`~elbowroom.safety.volume`: the paper's cones and elbow sphere, margins;
- :mod:`~elbowroom.safety.arcs`: sets of arcs on the circle;
- :mod:`~elbowroom.safety.joint_limits`: exact joint-limit arm-angle sets, the
  arm-angle rate bound;
- :mod:`~elbowroom.safety.clearance`: certified clearance arm-angle sets;
- :mod:`~elbowroom.safety.feasible`: the two combined, with diagnostics (and the
  factors' names re-exported);
- :mod:`~elbowroom.safety.fixed_links`: the wrist-flange link and the payload, which the
  arm angle cannot move.
"""
