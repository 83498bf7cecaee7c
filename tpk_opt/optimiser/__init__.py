"""The design path: the RK4 shooting graphs, the setting problem per depth and its methods, rows at
whole motor steps, robust rows, the lookup table and its refinement, and the optional compiled cache."""
