"""The cylinder and its valve along the charge's isentrope: Chebyshev series built once per launch.

An adiabatic cylinder keeps the entropy of its charge ``(P10, T0)``; the valve
is an isentropic nozzle from the cylinder's state, so its throat lies on the
same isentrope. Every property the launch needs from the cylinder side is then
a function of one variable:

* of ``y1 = ln(rho1 / rho10)`` on ``[Y_MIN, 0]``: the cylinder's ``ln p``, its
  ``G = d ln T / d ln rho`` (the temperature rate ``dT1/dt = G T1 d ln rho1/dt``)
  and the choked throat's ``ln p*``;
* of the throat's ``ln p`` (the chamber pressure, or ``p*`` when choked): its
  ``y`` and enthalpy ``h``. The cylinder's stagnation enthalpy is the same
  series at ``ln p1``, so the pressure drop's ``h1 - h_t`` vanishes with it.

The series are built inside the CasADi graph from the row's ``(P10, T0)`` with
the exact equation of state (:mod:`tpk_opt.gas.real_air`): an RK4 march in ``y`` of
``d ln T / dy = G`` through the Chebyshev-Lobatto nodes of ``[Y_THROAT_MIN, 0]``
gives a master series, on which the throats and the inversion are placed by
Newton's method. The launch's derivatives in ``P10`` and ``T0`` stay exact.
Accuracy against the exact equation (``tests/gas/test_design_series.py``): pressure
within 1e-6, enthalpy within 0.1 J/kg, mass flux within 2e-5 of CoolProp's
isentropic expansion. Below ``rho1 = rho10 exp(Y_MIN)`` the cylinder leaves
the series' domain (:func:`inside`).
"""
import functools
import math

import casadi as ca
import numpy as np

from tpk_opt.gas import real_air
from tpk_opt.gas.ideal import regularised_root

#: Lowest cylinder density of the domain, ``ln(rho1 / rho10)`` (half the charge's density).
Y_MIN = math.log(0.5)
#: Lowest density the throat series reach (the choked throat is about 0.45 lower in ``y``).
Y_THROAT_MIN = Y_MIN - 0.6
#: Degrees: the master series (per launch only), the cylinder's series in ``y1`` and the throat's
#: in ``ln p`` (every RK4 stage).
MASTER_DEGREE, CYLINDER_DEGREE, THROAT_DEGREE = 8, 6, 8
#: Newton steps that place the choked throats and invert ``ln p(y)`` on the series.
NEWTON_STEPS = 5
#: Scale of the enthalpy series [J/kg].
ENTHALPY_SCALE = 1e5
_PROPS = ("p_pa", "h_j_kg", "grueneisen")

#: Entries of the series vector (:func:`series`).
ENTRIES = (("rho10", 1), ("h0", 1), ("lp_min", 1), ("lp_max", 1), ("log_p", CYLINDER_DEGREE + 1),
           ("grueneisen", CYLINDER_DEGREE + 1), ("choked_log_p", CYLINDER_DEGREE + 1),
           ("throat_y", THROAT_DEGREE + 1), ("throat_enthalpy", THROAT_DEGREE + 1))
SIZE = sum(n for _, n in ENTRIES)
_OFFSET = dict(zip((k for k, _ in ENTRIES), np.cumsum([0] + [n for _, n in ENTRIES])[:-1].tolist()))
#: The charge temperatures [K] the series are built for: outside, the series are NaN (so a launch on
#: them is NaN and runs on the exact equation instead).
CHARGE_TEMPERATURE_K = (240.0, 360.0)


def chebyshev_basis(x, degree):
    """``[T_0(x), ..., T_degree(x)]`` by the three-term recurrence (floats, arrays or symbols)."""
    basis = [1.0 + 0.0 * x, x]
    while len(basis) <= degree:
        basis.append(2.0 * x * basis[-1] - basis[-2])
    return basis[:degree + 1]


def _lobatto(degree):
    """Chebyshev-Lobatto nodes ``cos(pi j / degree)``, from 1 down to -1, and the matrix that maps
    values there to Chebyshev coefficients."""
    nodes = np.cos(np.pi * np.arange(degree + 1) / degree)
    basis = np.polynomial.chebyshev.chebvander(nodes, degree)
    return nodes, np.linalg.inv(basis)


def _to_interval(x, lo, hi):
    return lo + (x + 1.0) * 0.5 * (hi - lo)


def _from_interval(v, lo, hi):
    return (2.0 * v - (lo + hi)) / (hi - lo)


def _dot(coefs, basis):
    total = coefs[0] * basis[0]
    for c, b in zip(coefs[1:], basis[1:]):
        total = total + c * b
    return total


def _fit(values, inverse):
    """Chebyshev coefficients (list of expressions) from values at Lobatto nodes."""
    return [sum(float(inverse[i, j]) * values[j] for j in range(len(values))) for i in range(len(values))]


def _derivative(coefs, x_slope):
    """Chebyshev coefficients of the derivative (per unit of the unmapped variable)."""
    n = len(coefs) - 1
    d = [0.0] * (n + 2)
    for k in range(n, 0, -1):
        d[k - 1] = d[k + 1] + 2.0 * k * coefs[k]
    d[0] = d[0] / 2.0
    return [c * x_slope for c in d[:n]]


def _state(rho, t):
    return real_air.properties(rho, t, _PROPS)


def _master(rho10, t0):
    """Exact ``(ln p, (h - h0) / ENTHALPY_SCALE, G)`` at the Lobatto nodes of ``[Y_THROAT_MIN, 0]``
    (RK4 in ``y`` of ``d ln T / dy = G``, one step between nodes) and ``h0``."""
    nodes, _ = _lobatto(MASTER_DEGREE)
    ys = [float(_to_interval(x, Y_THROAT_MIN, 0.0)) for x in nodes]
    lt = ca.log(t0)
    p, h0, g = _state(rho10, t0)
    values = [(ca.log(p), 0.0, g)]

    def slope(y, log_t):
        return _state(rho10 * math.exp(y), ca.exp(log_t))[2]
    for y_prev, y in zip(ys[:-1], ys[1:]):
        step = y - y_prev
        k2 = slope(y_prev + step / 2, lt + step / 2 * g)
        k3 = slope(y_prev + step / 2, lt + step / 2 * k2)
        lt = lt + step / 6 * (g + 2 * k2 + 2 * k3 + slope(y, lt + step * k3))
        p, h, g = _state(rho10 * math.exp(y), ca.exp(lt))
        values.append((ca.log(p), (h - h0) / ENTHALPY_SCALE, g))
    return [list(v) for v in zip(*values)], h0


def series(cylinder_pressure_pa, air_temperature_k):
    """The series vector of the isentrope through ``(P10, T0)`` (a column of :data:`SIZE` entries,
    :data:`ENTRIES`; expressions of the two inputs, CasADi symbols or floats)."""
    rho10 = real_air.density(cylinder_pressure_pa, air_temperature_k)
    (log_p, enthalpy, grueneisen), h0 = _master(rho10, air_temperature_k)
    _, inverse = _lobatto(MASTER_DEGREE)
    c_lp, c_h, c_g = (_fit(v, inverse) for v in (log_p, enthalpy, grueneisen))
    slope_y = 2.0 / (0.0 - Y_THROAT_MIN)
    c_dlp, c_dh = _derivative(c_lp, slope_y), _derivative(c_h, slope_y)

    def on_master(y):
        b = chebyshev_basis(_from_interval(y, Y_THROAT_MIN, 0.0), MASTER_DEGREE)
        return _dot(c_lp, b), _dot(c_h, b), _dot(c_g, b), _dot(c_dlp, b), _dot(c_dh, b)

    # the cylinder's nodes on [Y_MIN, 0]: ln p, G, and the choked throat, where the flux peaks:
    # 2 (h1 - h) = c^2 = (p / rho) d ln p / dy, by Newton in y from the ideal-gas throat of the
    # local exponent (the residual's slope in y taken as -2 dh/dy - c^2 (d ln p / dy - 1))
    nodes, inverse = _lobatto(CYLINDER_DEGREE)
    cyl_lp, cyl_g, choked_lp = [], [], []
    for x in nodes:
        y1 = _to_interval(x, Y_MIN, 0.0)
        lp1, h1, g1, kappa, _ = on_master(y1)
        y = y1 + ca.log(2.0 / (kappa + 1.0)) / (kappa - 1.0)
        for _ in range(NEWTON_STEPS):
            lp, h, _, dlp, dh = on_master(y)
            w2 = ca.exp(lp) / (rho10 * ca.exp(y)) * dlp
            y = y - (2.0 * ENTHALPY_SCALE * (h1 - h) - w2) / (-2.0 * ENTHALPY_SCALE * dh - w2 * (dlp - 1.0))
        cyl_lp.append(lp1)
        cyl_g.append(g1)
        choked_lp.append(on_master(y)[0])
    # the throat's nodes in ln p over [ln p(Y_THROAT_MIN), ln P10]: y by Newton on ln p(y), and h
    lp_min, lp_max = log_p[-1], log_p[0]
    t_nodes, t_inverse = _lobatto(THROAT_DEGREE)
    throat_y, throat_h = [], []
    for x in t_nodes:
        target = _to_interval(x, lp_min, lp_max)
        y = _to_interval(x, Y_THROAT_MIN, 0.0)
        for _ in range(NEWTON_STEPS):
            lp, _, _, dlp, _ = on_master(y)
            y = y - (lp - target) / dlp
        throat_y.append(y)
        throat_h.append(on_master(y)[1])
    c = ca.vertcat(rho10, h0, lp_min, lp_max, *_fit(cyl_lp, inverse), *_fit(cyl_g, inverse),
                   *_fit(choked_lp, inverse), *_fit(throat_y, t_inverse), *_fit(throat_h, t_inverse))
    low, high = CHARGE_TEMPERATURE_K
    return ca.if_else((air_temperature_k >= low) * (air_temperature_k <= high), c, ca.DM.nan(SIZE, 1))


@functools.lru_cache(maxsize=1)
def series_function():
    """``(P10 [Pa], T0 [K]) -> c``: :func:`series` as a CasADi function (built once)."""
    p10, t0 = ca.SX.sym("P10"), ca.SX.sym("T0")
    return ca.Function("tpk_isentrope_series", [p10, t0], [series(p10, t0)], ["P10", "T0"], ["c"])


def _entry(c, name):
    i, n = _OFFSET[name], dict(ENTRIES)[name]
    return [c[i + k] for k in range(n)] if n > 1 else c[i]


def cylinder(c, rho1, p_down):
    """``(p1, h1, G1, mass_flux)`` of the cylinder at density ``rho1`` [kg/m^3] on the series ``c``
    and the valve's isentropic mass flux [kg/(m^2 s)] to ``p_down`` [Pa] (choked or subcritical;
    zero for ``p_down >= p1``)."""
    rho10, h0 = _entry(c, "rho10"), _entry(c, "h0")
    y1 = ca.log(rho1 / rho10)
    b = chebyshev_basis(_from_interval(y1, Y_MIN, 0.0), CYLINDER_DEGREE)
    lp1, g1, lp_star = (_dot(_entry(c, k), b) for k in ("log_p", "grueneisen", "choked_log_p"))
    lp_min, lp_max = _entry(c, "lp_min"), _entry(c, "lp_max")

    def at_throat(lp, names):
        b_t = chebyshev_basis(_from_interval(lp, lp_min, lp_max), THROAT_DEGREE)
        return [_dot(_entry(c, k), b_t) for k in names]
    lp_t = ca.fmin(ca.fmax(ca.log(ca.fmax(p_down, 1.0)), lp_star), lp1)
    hn1, = at_throat(lp1, ("throat_enthalpy",))
    y_t, hn_t = at_throat(lp_t, ("throat_y", "throat_enthalpy"))
    p1 = ca.exp(lp1)
    rho_t = rho10 * ca.exp(y_t)
    q = ENTHALPY_SCALE * (hn1 - hn_t)
    # as the ideal gas: term = flux^2 / (p1 rho1), regularised below FLOW_SMOOTHING^2
    flux = ca.sqrt(p1 * rho1) * regularised_root(2.0 * q * rho_t * rho_t / (p1 * rho1))
    return p1, h0 + ENTHALPY_SCALE * hn1, g1, flux


def inside(c, rho1):
    """1 where the cylinder density ``rho1`` lies in the series' domain, ``ln(rho1 / rho10)`` in
    ``[Y_MIN, 1e-3]``, else 0 (expression)."""
    rho10 = _entry(c, "rho10")
    return (rho1 >= math.exp(Y_MIN) * rho10) * (rho1 <= math.exp(1e-3) * rho10)
