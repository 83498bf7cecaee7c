"""An independent real-gas launch built on CoolProp properties (HEOS "Air", Lemmon et al. 2000).

Written from the balances without tpk_opt's model code and in other states: total internal
energies instead of temperatures, ``dU1/dt = -mdot h1``, ``dU2/dt = mdot h1 - p2 F v``, every
property from a CoolProp flash (``rho, u``), and the valve flow from CoolProp's own isentropic
expansion (the throat where ``2 (h0 - h) = c^2`` found by ``brentq`` on pressure-entropy
flashes, or ``p_down`` above it). Integrated with ``solve_ivp`` (DOP853) to the exit event.
"""
import math

import CoolProp
import CoolProp.CoolProp as CP
import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

G0 = 9.80665


class Air:
    """CoolProp states of air (one AbstractState, reused)."""

    def __init__(self):
        self.state = CoolProp.AbstractState("HEOS", "Air")

    def du(self, rho, u):
        self.state.update(CP.DmassUmass_INPUTS, rho, u)
        return self.state.p(), self.state.T(), self.state.hmass()

    def pt(self, p, t):
        self.state.update(CP.PT_INPUTS, p, t)
        return self.state.rhomass(), self.state.umass()

    def ps(self, p, s):
        self.state.update(CP.PSmass_INPUTS, p, s)
        return self.state.rhomass(), self.state.hmass(), self.state.speed_sound()

    def stagnation(self, rho, u):
        self.state.update(CP.DmassUmass_INPUTS, rho, u)
        return self.state.p(), self.state.hmass(), self.state.smass()

    def mass_flux(self, rho0, u0, p_down):
        """Isentropic nozzle flux [kg/(m^2 s)] from the stagnation state to ``p_down``."""
        p0, h0, s0 = self.stagnation(rho0, u0)
        if p_down >= p0:
            return 0.0

        def sonic(p):
            _, h, c = self.ps(p, s0)
            return 2.0 * (h0 - h) - c * c

        p_star = brentq(sonic, 0.2 * p0, 0.95 * p0, xtol=1e-9 * p0, rtol=1e-13)
        rho, h, _ = self.ps(max(p_down, p_star), s0)
        return rho * math.sqrt(max(2.0 * (h0 - h), 0.0))


def launch(la, pressure_bar, area_mm2, rtol=1e-9):
    """``dict(exit_speed, exit_time, peak_overload)`` of a real-gas launch of launcher ``la``."""
    air = Air()
    fp = math.pi * la.caliber_m ** 2 / 4
    v1, v20, p_out = la.cylinder_volume_m3, la.chamber_volume_m3, pressure_bar * 1e5
    area = la.discharge_coefficient * area_mm2 * 1e-6

    def parts(y):
        m1, e1, m2, e2, x, v = y
        v2 = v20 + fp * x
        rho1, u1, rho2, u2 = m1 / v1, e1 / m1, m2 / v2, e2 / m2
        p1, _, h1 = air.du(rho1, u1)
        p2, _, _ = air.du(rho2, u2)
        mdot = area * air.mass_flux(rho1, u1, p2)
        acc = (p2 - p_out) * fp / la.vehicle_mass_kg
        if x <= 0 and v <= 0:
            acc = max(acc, 0.0)
        return np.array([-mdot, -mdot * h1, mdot, mdot * h1 - p2 * fp * v, v, acc])

    rho10, u10 = air.pt(la.cylinder_pressure_bar * 1e5, la.air_temperature_k)
    rho20, u20 = air.pt(p_out, la.air_temperature_k)
    y0 = [rho10 * v1, rho10 * v1 * u10, rho20 * v20, rho20 * v20 * u20, 0.0, 0.0]
    exit_ = lambda t, y: y[4] - la.stroke_m  # noqa: E731
    exit_.terminal, exit_.direction = True, 1
    sol = solve_ivp(lambda t, y: parts(y), (0.0, 5.0), y0, method="DOP853", rtol=rtol,
                    atol=np.abs(np.array(y0)) * 1e-12 + np.array([0, 0, 0, 0, 1e-12, 1e-12]),
                    events=[exit_], dense_output=True)
    assert sol.t_events[0].size, "the reference launch does not exit"
    t_exit = sol.t_events[0][0]
    # the peak overload on a fine grid of the dense output, refined by a parabola through the best three
    ts = np.linspace(0.0, t_exit, 4001)
    n = np.array([parts(sol.sol(t))[5] / G0 for t in ts])
    k = int(np.clip(np.argmax(n), 1, len(ts) - 2))
    a, b, c = n[k - 1], n[k], n[k + 1]
    peak = b + 0.125 * (a - c) ** 2 / (2 * b - a - c) if 2 * b - a - c > 0 else b
    return {"exit_speed": sol.y_events[0][0][5], "exit_time": t_exit, "peak_overload": peak}
