"""Sizing the launcher for a whole depth range: the multi-scenario NLP, its robust corners, its
outcome, and ``design()`` / ``tradeoff()``."""
