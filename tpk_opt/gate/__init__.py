"""The gate: a table re-simulated independently of the design path (pinned configuration, verified
claims, the best safe setting, every point and step). Imports nothing of the design path."""
