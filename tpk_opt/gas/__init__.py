"""The air in the launcher: the ideal gas and the isentropic orifice, real-gas air (Lemmon et al. 2000)
and its nozzle, the design path's series along the charge's isentrope and the dilute chamber fit, and
the gas choice behind one interface (``thermo``)."""
