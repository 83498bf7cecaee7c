"""The design path: the fixed RK4 grid and its overload points, the CasADi shooting graphs of a launch,
their mapped evaluation for many rows (batch Newton, the exact exit, the peak on the RK4 solution) and
what a shot returns. What the setting problem, the table, sizing, the valve schedule and the Monte Carlo
launch."""
