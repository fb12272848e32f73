"""The default scenario (``agrigraph demo``): the ground robot in the simulated field, closed loop."""
