"""Isentropic nozzle flow of real-gas air (choked and subcritical), symbolic in CasADi.

The valve is an isentropic nozzle fed from the cylinder's stagnation state
``(rho0, T0)`` (the gas in the cylinder is at rest). Along the isentrope the
temperature follows the Grueneisen parameter ``G = (dp/dT)_rho / (rho c_v)``,
``d ln T / d ln rho = G(rho, T)``, integrated with classical Runge-Kutta steps
in ``ln rho`` (``ln T`` is nearly linear in ``ln rho``, exactly so for an ideal
gas, so a few steps are exact to well below 1e-6). The mass flux through the
throat is ``g = rho sqrt(2 (h0 - h))``:

* choked: the throat is where the flow speed equals the speed of sound,
  ``2 (h0 - h) = c^2`` (the flux's maximum along the isentrope); it is reached
  from the ideal-gas throat density with the stagnation state's isentropic
  exponent ``kappa = rho c^2 / p`` and placed by Newton steps along the isentrope;
* subcritical (``p_down`` above the choked throat pressure ``p*``): the throat
  pressure is ``p_down``, reached from the choked throat by Newton steps on
  ``p`` (``dp / d ln rho = rho c^2``). With ``p_eff = max(p_down, p*)`` both
  regimes are one expression, continuously differentiable at ``p*`` where the
  flux has its maximum.

Below a pressure drop of about 1e-8 the root ``sqrt(h0 - h)`` is regularised as
the ideal gas's (:data:`tpk_opt.gas.ideal.FLOW_SMOOTHING`). Tests: within 0.5 % (in
practice 1e-5) of an isentropic expansion computed with CoolProp over
20-250 bar, 200-350 K, both regimes.
"""
import functools

import casadi as ca

from tpk_opt.gas.ideal import regularised_root
from tpk_opt.gas.real_air import evaluate, properties

#: RK4 steps from the stagnation state to the ideal-gas throat estimate (their ends are the
#: interpolation's knots), and Newton steps that place the choked throat on the isentrope.
MARCH_STEPS, CHOKE_NEWTON_STEPS = 2, 2
_NAMES = ("p_pa", "h_j_kg", "sound_speed2_m2_s2", "grueneisen")


def _state(log_rho, log_t):
    """``(p, h, c^2, d ln T / d ln rho)`` at ``(ln rho, ln T)``."""
    return properties(ca.exp(log_rho), ca.exp(log_t), _NAMES)


def _isentrope_step(log_rho, log_t, slope, step, stages):
    """``ln T`` after a step ``step`` in ``ln rho`` along the isentrope (``slope`` = Grueneisen
    parameter at the start): classical RK4 (``stages=4``) or the midpoint rule (``stages=2``)."""
    def g(lr, lt):
        return _state(lr, lt)[3]
    if stages == 2:
        return log_t + step * g(log_rho + step / 2, log_t + step / 2 * slope)
    k2 = g(log_rho + step / 2, log_t + step / 2 * slope)
    k3 = g(log_rho + step / 2, log_t + step / 2 * k2)
    k4 = g(log_rho + step, log_t + step * k3)
    return log_t + step / 6 * (slope + 2 * k2 + 2 * k3 + k4)


def isentrope_knots(rho0, t0):
    """States on the isentrope from the stagnation state ``(rho0, T0)`` to the choked throat:
    a list of ``(ln rho, ln T, p, h, c^2)``, the last the throat (``2 (h0 - h) = c^2``).

    :data:`MARCH_STEPS` RK4 steps in ``ln rho`` reach the ideal-gas throat of the stagnation
    exponent ``kappa0 = rho0 c0^2 / p0``; Newton steps on ``2 (h0 - h) - c^2`` (whose derivative
    in ``ln rho`` is about ``-(kappa + 1) c^2``) with midpoint steps place the throat.
    """
    lr, lt = ca.log(rho0), ca.log(t0)
    p, h0, w2, g = _state(lr, lt)
    knots = [(lr, lt, p, h0, w2)]
    kappa0 = rho0 * w2 / p
    step = ca.log(2.0 / (kappa0 + 1.0)) / (kappa0 - 1.0) / MARCH_STEPS
    for _ in range(MARCH_STEPS):
        lt, lr = _isentrope_step(lr, lt, g, step, 4), lr + step
        p, h, w2, g = _state(lr, lt)
        knots.append((lr, lt, p, h, w2))
    for _ in range(CHOKE_NEWTON_STEPS):
        newton = (2.0 * (h0 - h) - w2) / ((ca.exp(lr) * w2 / p + 1.0) * w2)
        lt, lr = _isentrope_step(lr, lt, g, newton, 2), lr + newton
        p, h, w2, g = _state(lr, lt)
    knots[-1] = (lr, lt, p, h, w2)
    return knots


def _hermite(s, y0, m0, y1, m1, width):
    """Cubic Hermite interpolant at ``s`` in [0, 1] of values ``y0, y1`` and slopes ``m0, m1``
    per unit of an abscissa whose interval is ``width``."""
    return ((1 + 2 * s) * (1 - s) ** 2 * y0 + s * (1 - s) ** 2 * width * m0
            + s * s * (3 - 2 * s) * y1 + s * s * (s - 1) * width * m1)


def mass_flux_expression(rho0, t0, p_down):
    """Mass flux ``rho_t sqrt(2 (h0 - h_t))`` [kg/(m^2 s)] through an ideal isentropic nozzle
    (expression), zero for ``p_down >= p0`` (no reverse flow).

    The throat pressure is ``max(p_down, p*)``. Between the knots of :func:`isentrope_knots`
    the isentrope's ``ln rho`` and ``q = h0 - h`` are cubic Hermite interpolants in ``ln p``,
    with their exact slopes ``d ln rho / d ln p = p / (rho c^2)`` and ``dq / d ln p = -p / rho``
    at the knots; the choked flux is the throat knot's own.
    """
    knots = isentrope_knots(rho0, t0)
    h0 = knots[0][3]
    lp = [ca.log(k[2]) for k in knots]
    target = ca.fmin(ca.fmax(ca.log(ca.fmax(p_down, 1e-9 * knots[0][2])), lp[-1]), lp[0])
    log_rho, q = knots[-1][0], h0 - knots[-1][3]
    for i in reversed(range(len(knots) - 1)):  # the interval [lp[i+1], lp[i]] holding the target
        (lr_a, _, p_a, h_a, w2_a), (lr_b, _, p_b, h_b, w2_b) = knots[i], knots[i + 1]
        width = lp[i + 1] - lp[i]
        s = (target - lp[i]) / width
        rho_a, rho_b = ca.exp(lr_a), ca.exp(lr_b)
        lr_s = _hermite(s, lr_a, p_a / (rho_a * w2_a), lr_b, p_b / (rho_b * w2_b), width)
        q_s = _hermite(s, h0 - h_a, -p_a / rho_a, h0 - h_b, -p_b / rho_b, width)
        inside = target >= lp[i + 1]
        log_rho, q = ca.if_else(inside, lr_s, log_rho), ca.if_else(inside, q_s, q)
    rho, p0 = ca.exp(log_rho), knots[0][2]
    # as the ideal gas: term = flux^2 / (p0 rho0), regularised below FLOW_SMOOTHING^2
    return ca.sqrt(p0 * rho0) * regularised_root(2.0 * q * rho * rho / (p0 * rho0))


@functools.lru_cache(maxsize=1)
def mass_flux_function():
    """``(rho0 [kg/m^3], T0 [K], p_down [Pa]) -> mass flux [kg/(m^2 s)]`` (CasADi, built once)."""
    rho0, t0, p_down = ca.SX.sym("rho0"), ca.SX.sym("T0"), ca.SX.sym("p_down")
    return ca.Function("real_air_mass_flux", [rho0, t0, p_down], [mass_flux_expression(rho0, t0, p_down)],
                       ["rho0", "T0", "p_down"], ["mass_flux"])


def mass_flux(rho0, t0, p_down):
    """Mass flux [kg/(m^2 s)] of real-gas air from stagnation ``(rho0, T0)`` to ``p_down`` [Pa]
    (floats, arrays or CasADi symbols); multiply by ``mu A`` for the mass flow."""
    return evaluate(mass_flux_function(), rho0, t0, p_down)[0]
