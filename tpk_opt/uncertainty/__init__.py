"""Launches drawn from the tolerance box: Monte Carlo (with the design path's predictions near a
reference launch) and FORM / importance sampling of rare events."""
