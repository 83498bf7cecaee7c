"""The valve moving during the launch: the optimal-control problem and ``schedule()``."""
