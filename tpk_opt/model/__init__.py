"""The launch: the ODE as CasADi functions, the adaptive reference simulation, exact sensitivities,
and the launch with a moving valve and its re-simulation."""
