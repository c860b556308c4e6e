"""Closed-loop swimming: pose filter, heading controller, (integral) line-of-sight guidance,
goals and paths, keep-in-tank (the pure core), and the pilot node (:mod:`fish_pilot.node`)."""
