"""The residuals of a fit to firings, and their Jacobian with respect to the fitted keys.

A residual is ``(model - measured) / scale`` with the scale the measurement's standard error
``std / sqrt(N)`` (the fit gives a measurement without a stated deviation its noise floor first,
:mod:`~tpk_opt.calibration.noise`; without either, the scale is the measured value: a relative error).

Derivatives are exact (CasADi forward sensitivities through CVODES,
:func:`tpk_opt.model.sensitivity.figure_derivatives`) for the keys of the model's parameter vector
and the stroke; the full-open area ``valve_area_max_mm2`` moves the area of every firing whose
valve is fully open or set by angle or motor steps (the geometric characteristic scales with it).
The geometry's other keys (volumes, caliber, wall areas and heat transfer) enter the CasADi
functions as constants: their derivatives are central differences of the adaptive simulation with
a relative step of :data:`GEOMETRY_STEP` (error about 1e-6 relative; forward differences where the step
would cross 0, of :data:`ZERO_STEP` at 0), and the result says so. At
an instant opening (``opening_time_s = 0``, where the model switches its ramp off) and without a
holdback (``release_force_n = 0``, where it skips the hold) the figures change with the key's square,
so the exact derivative there is 0: it is a forward difference of :data:`ONE_SIDED_AT_ZERO`'s step.
"""
import dataclasses
import math
import re
from dataclasses import dataclass

import numpy as np

from tpk_opt.config.keys import USER_PARAMETERS
from tpk_opt.core.errors import ConfigError, InputError, SolverError
from tpk_opt.core.interrupt import raise_if_received
from tpk_opt.model.sensitivity import figure_derivatives
from tpk_opt.model.simulate import simulate

#: Relative step of the central differences for geometry keys [-].
GEOMETRY_STEP = 1e-5
#: Step of the forward difference of a geometry key at 0 (a wall heat transfer switched off) [its unit].
ZERO_STEP = 1e-3
#: Step of the one-sided difference in the opening time at an instant opening [s].
OPENING_STEP_S = 1e-5
#: Keys whose figures change with their square at 0 (the model switches the effect off there), and the
#: step of their one-sided difference at 0 [the key's unit]: the opening ramp [s], the holdback [N].
ONE_SIDED_AT_ZERO = {"opening_time_s": OPENING_STEP_S, "release_force_n": 10.0}
#: Keys of the model's parameter vector (fitted or per firing, they reuse the CasADi functions); the
#: full-open area is not among them: it sets the area of a fully open firing, so it changes the launcher.
PHYSICS_KEYS = {name: spec for name, spec in USER_PARAMETERS.items()
                if spec.si_name is not None and name not in ("pressure_bar", "area_mm2", "valve_area_max_mm2")}


def exact_keys():
    """The keys whose derivatives are exact CasADi sensitivities."""
    return set(PHYSICS_KEYS) | {"stroke_m", "valve_area_max_mm2"}


@dataclass
class Evaluation:
    """The residuals of a fit at one point of the fitted keys.

    Attributes
    ----------
    residuals : ndarray
        One per measured figure of every firing [-].
    jacobian : ndarray or None
        ``d residual / d key`` (rows: residuals, columns: the fitted keys) [per key unit].
    rows : list of dict
        Per firing: inputs, measured and model figures, residuals, ``exited`` and ``model_status``.
    violations : list of str
        Firings whose outcome the model contradicts (an ``exited`` that it does not reproduce, or a
        measured firing that does not exit in the model).
    relative_errors : ndarray
        ``model / measured - 1`` of every measured figure [-].
    owners : ndarray
        The firing (its position in the problem's list) of every residual.
    sources : ndarray of str
        Where every residual's deviation comes from (:attr:`Measurement.origin`; ``"relative"``: a
        measurement without one, whose residual is the relative error).
    figures : ndarray of str
        The measured figure of every residual.
    """

    residuals: np.ndarray
    jacobian: np.ndarray | None
    rows: list
    violations: list
    relative_errors: np.ndarray
    owners: np.ndarray | None = None
    sources: np.ndarray | None = None
    figures: np.ndarray | None = None

    @property
    def cost(self):
        """Sum of squared residuals (chi-squared when every measurement has a std) [-]."""
        return float(self.residuals @ self.residuals)


class FitProblem:
    """The firings, the base launcher and the fitted keys: residuals at any point of the keys.

    Parameters
    ----------
    launcher : Launcher
        Every value that is neither fitted nor set per firing.
    firings : list of Firing
    keys : sequence of str
        The fitted ``[launcher]`` keys.
    """

    def __init__(self, launcher, firings, keys, label="firing"):
        self.launcher, self.firings, self.keys, self.label = launcher, list(firings), tuple(keys), label
        # the fit moves values about: the tolerance box (which must stay in each key's range) is not
        # the fit's business, so the launchers it simulates carry none
        boxes = [f for f in dataclasses.fields(launcher) if f.name.startswith(("tolerance_", "uncertainty_"))]
        self._free = launcher.replace(**{f.name: 0 for f in boxes})
        for f in self.firings:
            both = sorted(set(f.launcher_values) & set(self.keys))
            if both:
                raise InputError(f"--fit {both[0]}: the firings file sets it per firing (line {f.line}); "
                                 "a key is fitted or given, not both")
            self._validate(f)

    def _validate(self, f):
        """One-line errors for a firing the launcher cannot make (naming its line)."""
        where = f"{self.label} at line {f.line}"
        try:
            la = self._free.replace(**f.launcher_values)
        except ConfigError as exc:
            raise InputError(f"{where}: {exc}") from None
        if f.pressure_bar >= la.cylinder_pressure_bar:
            raise InputError(f"{where}: pressure_bar = {f.pressure_bar:g} is not below the charge "
                             f"cylinder_pressure_bar = {la.cylinder_pressure_bar:g}")
        if f.valve is None:
            return
        column, value = f.valve
        top = {"angle_deg": la.valve.closing_angle_deg, "motor_steps": la.max_motor_steps,
               "area_mm2": la.valve_area_max_mm2 if "valve_area_max_mm2" not in self.keys else math.inf}[column]
        inside = {"angle_deg": 0 <= value < top, "motor_steps": 0 <= value <= top, "area_mm2": 0 < value <= top}
        if not inside[column]:
            raise InputError(f"{where}: {column} = {value:g} is outside the valve's range (0 ... {top:g}"
                             + (", open" if column == "area_mm2" else ", closed at the end") + ")")

    def _launcher(self, firing, theta):
        """The firing's launcher (fitted and per-firing keys that the parameter vector does not hold)."""
        changes = {k: v for k, v in {**theta, **firing.launcher_values}.items() if k not in PHYSICS_KEYS}
        return self._free.replace(**changes) if changes else self._free

    def _physics(self, firing, theta):
        """The SI overrides of the parameter vector: fitted and per-firing keys it holds."""
        values = {k: v for k, v in {**theta, **firing.launcher_values}.items() if k in PHYSICS_KEYS}
        return {PHYSICS_KEYS[k].si_name: v * PHYSICS_KEYS[k].to_si for k, v in values.items()}

    @staticmethod
    def _area(launcher, firing):
        if firing.valve is None:
            return launcher.valve_area_max_mm2
        column, value = firing.valve
        if column == "area_mm2":
            if value > launcher.valve_area_max_mm2:
                raise InputError(f"firing at line {firing.line}: area_mm2 = {value:g} is larger than the "
                                 f"full-open area valve_area_max_mm2 = {launcher.valve_area_max_mm2:g}")
            return value
        if column == "angle_deg":
            return float(launcher.area_at_angle_mm2(value))
        return float(launcher.area_at_steps_mm2(value))

    def _simulate(self, firing, theta):
        """``(launcher, physics, area, launch)`` of a firing with the keys at ``theta``; a launch the
        model refuses or cannot integrate is an InputError naming the firing's line."""
        la, physics = self._launcher(firing, theta), self._physics(firing, theta)
        area = self._area(la, firing)
        try:
            return la, physics, area, simulate(la, firing.pressure_bar, area, **physics)
        except (InputError, SolverError) as exc:
            raise InputError(f"{self.label} at line {firing.line}: {exc}") from None

    def evaluate(self, values, jacobian=True):
        """Residuals (and their Jacobian) with the fitted keys at ``values`` (a sequence in key order)."""
        theta = dict(zip(self.keys, (float(v) for v in values)))
        res, rel, jac, rows, violations, owners, sources, figures = [], [], [], [], [], [], [], []
        for index, f in enumerate(self.firings):
            la, physics, area, result = self._simulate(f, theta)
            row = {**f.inputs(), "area_mm2": area, "exited": f.exited, "model_status": result.status}
            rows.append(row)
            if f.exited == 0 and result.success:
                violations.append(f"line {f.line}: the vehicle stayed in the tube, the model leaves it at "
                                  f"{result.exit_speed_mps:.3f} m/s")
            if not f.measured:
                if f.exited == 1 and not result.success:
                    violations.append(f"line {f.line}: the vehicle left the tube, the model's does not")
                continue
            if not result.success:
                violations.append(f"line {f.line}: measured, but the model's vehicle does not leave the tube")
                continue
            derivs = self._derivatives(f, theta, la, area, physics, result) if jacobian else None
            for figure, m in f.measured.items():
                model = getattr(result, figure)
                r = (model - m.value) / m.scale()
                res.append(r)
                owners.append(index)
                sources.append(m.origin if m.std is not None else "relative")
                figures.append(figure)
                rel.append(model / m.value - 1.0)
                row.update({figure: m.value, f"model_{figure}": model, f"residual_{figure}": r})
                if m.std is not None:
                    row.update({f"{figure}_std": m.std, f"{figure}_std_from": m.origin, "shots": m.shots})
                if jacobian:
                    jac.append([derivs[figure][k] / m.scale() for k in self.keys])
        jac = np.array(jac, float).reshape(len(res), len(self.keys)) if jacobian else None
        return Evaluation(np.array(res, float), jac, rows, violations, np.array(rel, float), np.array(owners, int),
                          np.array(sources, dtype=object), np.array(figures, dtype=object))

    def _derivatives(self, firing, theta, launcher, area, physics, result):
        """``figure -> {key: d figure / d key}`` at one firing."""
        names = [k for k in self.keys if k in PHYSICS_KEYS or k == "stroke_m"]
        full_open = "valve_area_max_mm2" in self.keys
        if full_open:
            names += ["area_mm2"] + (["valve_area_max_mm2"] if "valve_area_max_mm2" in USER_PARAMETERS else [])
        try:
            _, d = figure_derivatives(launcher, firing.pressure_bar, area, tuple(dict.fromkeys(names)), result,
                                      **physics)
        except RuntimeError as exc:  # CVODES failed on the sensitivities (at rare horizons; the launch ran)
            raise_if_received()  # unless a signal interrupted them
            code = re.search(r'CVode returned "(\w+)"', str(exc))
            raise InputError(f"{self.label} at line {firing.line}: CVODES failed on the sensitivities "
                             f"({code.group(1) if code else 'no return code'})") from None
        out = {figure: dict(values) for figure, values in d.items()}
        if full_open:  # the area follows A_max unless the firing gives the area itself
            follows = firing.valve is None or firing.valve[0] != "area_mm2"
            share = area / launcher.valve_area_max_mm2 if follows else 0.0
            for figure in out:
                # plus the partial derivative where the model holds A_max itself (the opening ramp)
                out[figure]["valve_area_max_mm2"] = (out[figure]["area_mm2"] * share
                                                     + out[figure].get("valve_area_max_mm2", 0.0))
        for key in self.keys:
            if key not in exact_keys():
                near_zero = theta[key] - GEOMETRY_STEP * max(abs(theta[key]), 1e-12) < 0
                self._difference(firing, theta, key, out, result if near_zero else None,
                                 ZERO_STEP if theta[key] == 0 else None)
            elif key in ONE_SIDED_AT_ZERO and theta[key] == 0.0:
                # at 0 the model switches the ramp (the hold) off: its exact derivative is the switch's, 0;
                # the derivative that matters at this bound is the one-sided one
                self._difference(firing, theta, key, out, result, ONE_SIDED_AT_ZERO[key])
        return out

    def _difference(self, firing, theta, key, out, base=None, step=None):
        """Central differences of the figures in ``key`` (or, with the launch ``base`` at ``theta``, a
        forward difference of ``step``) into ``out``."""
        value = theta[key]
        h = step or GEOMETRY_STEP * max(abs(value), 1e-12)
        figures = []
        for sign in (1,) if base is not None else (1, -1):
            r = self._simulate(firing, {**theta, key: value + sign * h})[3]
            if not r.success:
                raise InputError(f"--fit {key}: a step of {h:.3g} from {value:.6g} stops the launch at line "
                                 f"{firing.line}; the derivative cannot be taken there")
            figures.append(r)
        if base is not None:
            figures.append(base)
        span = h if base is not None else 2 * h
        for figure in out:
            out[figure][key] = (getattr(figures[0], figure) - getattr(figures[1], figure)) / span

