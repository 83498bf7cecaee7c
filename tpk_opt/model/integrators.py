"""CVODES integrators of the scaled launch model with the time since ignition explicit.

The model's state carries the time since ignition (``STATE.t_s``, ``dt/dt = 1``: the main valve's
opening ramp). An adaptive integrator that carried it as a state would count it in its error
norm and so take other steps than it took before the time was a state; here CVODES integrates
every other state and is given the time explicitly, ``t = t_start + H tau`` (``t_start`` the time
state of the initial state, ``tau`` in [0, 1] the scaled time), so a launch with an instant
opening is integrated exactly as before, bit for bit.
"""
import casadi as ca
import numpy as np

from tpk_opt.model.dynamics import PHYSICAL, STATE, STATES

#: The states CVODES integrates (all but the time since ignition), in order.
_KEEP = list(PHYSICAL)


class TimedIntegrator:
    """``(x0, p) -> {"xf": ...}``: the scaled states at the fractions ``grid`` of ``H`` from ``x0``.

    Called like a CasADi integrator (``x0`` the scaled state of :data:`STATES`, ``p = [p; H]``,
    ``H`` [s]); numbers give a numpy array (one column per point of the grid), CasADi symbols an
    expression (differentiable: CVODES's forward sensitivities).
    """

    def __init__(self, model, name, grid, options):
        y, q, f_y = model.scaled_dae()
        tau, t_start = ca.SX.sym("tau"), ca.SX.sym("t_start")
        self.t_scale, self.grid = float(model.scale[STATE.t_s]), np.asarray(grid, float)
        f_z = ca.substitute(f_y[_KEEP], y[STATE.t_s], (t_start + q[-1] * tau) / self.t_scale)
        dae = {"x": y[_KEEP], "t": tau, "p": ca.vertcat(q, t_start), "ode": f_z}
        self.inner = ca.integrator(name, "cvodes", dae, 0.0, [float(g) for g in self.grid], options)

    def __call__(self, x0, p):
        if isinstance(x0, (ca.MX, ca.SX)) or isinstance(p, (ca.MX, ca.SX)):
            t0 = x0[STATE.t_s] * self.t_scale
            z_f = self.inner(x0=x0[_KEEP], p=ca.vertcat(p, t0))["xf"]
            rows = [z_f[_KEEP.index(i), :] if i != STATE.t_s else
                    (t0 + p[-1] * ca.DM(self.grid).T) / self.t_scale for i in range(len(STATES))]
            return {"xf": ca.vertcat(*rows)}
        x0, p = np.asarray(x0, float).ravel(), [float(v) for v in np.asarray(p, float).ravel()]
        t0 = x0[STATE.t_s] * self.t_scale
        z_f = np.asarray(self.inner(x0=x0[_KEEP], p=p + [t0])["xf"])
        out = np.empty((len(STATES), z_f.shape[1]))
        out[_KEEP] = z_f
        out[STATE.t_s] = (t0 + p[-1] * self.grid) / self.t_scale
        return {"xf": out}
