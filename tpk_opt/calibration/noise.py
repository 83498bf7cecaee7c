"""What a measurement's deviation is when the firings file states none, and repeated rows.

**Noise floor.** A measured figure without its ``<figure>_std`` column enters the fit with a stated
standard deviation of one shot, its floor (:data:`DEFAULT_NOISE`, or ``--noise NAME=VALUE``): the
residual is then ``(model - measured) / (floor / sqrt(N))`` like a stated one's, and the fit's
intervals never rest on the residual scatter alone (two or three firings say almost nothing about
it: their scatter may be 0 by chance, or by construction when the keys interpolate the firings).
The defaults are relative deviations:

* exit speed, peak overload and peak chamber pressure: 1 % of the measurement. How closely a
  calibrated model of this kind reproduces a measured series: the seed's fit to the thesis's
  Table 1 leaves rms errors of 0.87 % on the speeds and 1.03 % on the overloads. It is also the
  order of a firing's repeatability (a charge known to 1 % moves the overload by about 1 %) and of
  the instruments (light screens 0.1-0.5 %, a calibrated accelerometer or a dynamic pressure
  transducer 1-2 % of reading). Speed and overload take the same floor, so Table 1's fit weighs
  its 20 relative errors alike, as the seed's calibration (the embedded defaults) does.
* exit time: 2 %: the delay between the firing command and the valve's opening, and the exit
  sensor's position, add a few milliseconds to exit times of 0.05-0.4 s.

A floor is a lower limit, not an estimate: where the firings scatter more, the intervals follow the
scatter (:mod:`tpk_opt.calibration.assessment`).

**Repeated rows.** Rows with the same operating point (pressure, per-firing launcher values, valve
setting and outcome) are shots of one firing: :func:`merge_repeats` makes them one, each figure the
mean of every shot, the shots summed, and its deviation the larger of the rows' (root mean square
over the shots) and the scatter of the rows' means (``sqrt(sum N_i (x_i - mean)^2 / (k - 1))``, an
estimate of one shot's deviation). Degrees of freedom are counted by distinct operating points: a
firing written twice is not two firings' evidence about the scatter.
"""
import math
from dataclasses import dataclass, replace

from tpk_opt.calibration.firings import MEASURABLE, MIN_RELATIVE_STD, Measurement
from tpk_opt.core.errors import InputError


@dataclass(frozen=True)
class Floor:
    """The standard deviation of one shot of a figure that states none.

    Attributes
    ----------
    value : float
        A fraction of the measurement (``relative``) or a deviation in the figure's unit.
    relative : bool
    """

    value: float
    relative: bool

    def std(self, measured):
        """The deviation of a measurement of ``measured`` [the figure's unit]."""
        return self.value * abs(measured) if self.relative else self.value

    def __str__(self):
        return f"{100 * self.value:g} %" if self.relative else f"{self.value:g}"


#: The floors of the measurable figures (see the module's docstring for where they come from).
DEFAULT_NOISE = {"exit_speed_mps": Floor(0.01, True), "peak_overload_g": Floor(0.01, True),
                 "peak_pressure_bar": Floor(0.01, True), "exit_time_s": Floor(0.02, True)}
assert set(DEFAULT_NOISE) == set(MEASURABLE)


def _floor(name, value):
    """A floor from ``"2%"`` (relative) or a number (the figure's unit); one-line errors naming --noise."""
    where = f"--noise {name}={value}"
    if name not in MEASURABLE:
        raise InputError(f"{where}: not a measured figure; one of {', '.join(MEASURABLE)}")
    if isinstance(value, Floor):
        return value
    text = str(value).strip()
    relative = text.endswith("%")
    try:
        number = float(text[:-1] if relative else text)
    except ValueError:
        raise InputError(f"{where}: not a number (a deviation in the figure's unit, or a percentage: 2%)") from None
    if not (math.isfinite(number) and number > 0):
        raise InputError(f"{where}: must be positive and finite")
    if relative and not MIN_RELATIVE_STD * 100 <= number < 100:
        raise InputError(f"{where}: a relative floor is at least {MIN_RELATIVE_STD * 100:g} % and below 100 %")
    return Floor(number / 100 if relative else number, relative)


def parse_noise(spec=None):
    """The floors of every figure: :data:`DEFAULT_NOISE` with ``spec`` over it.

    Parameters
    ----------
    spec : dict or sequence of str, optional
        ``{figure: value}`` (a number in the figure's unit, a string ``"2%"``, or a :class:`Floor`),
        or ``["NAME=VALUE", ...]`` as ``--noise`` gives them.

    Raises
    ------
    InputError
        One line starting ``--noise NAME=VALUE:``.
    """
    floors = dict(DEFAULT_NOISE)
    if not spec:
        return floors
    if not isinstance(spec, dict):
        items = {}
        for text in spec:
            name, sep, value = str(text).partition("=")
            if not sep:
                raise InputError(f"--noise {text}: expected NAME=VALUE (a figure's deviation of one shot: "
                                 "exit_speed_mps=0.2 or exit_speed_mps=1%)")
            items[name.strip()] = value
        spec = items
    for name, value in spec.items():
        floors[name] = _floor(name, value)
    return floors


def with_noise(firings, floors):
    """The firings with every measurement that states no deviation at its floor (``origin "floor"``).

    Raises
    ------
    InputError
        A floor below :data:`~tpk_opt.calibration.firings.MIN_RELATIVE_STD` of its measurement.
    """
    out = []
    for f in firings:
        measured = {}
        for figure, m in f.measured.items():
            if m.std is None:
                std = floors[figure].std(m.value)
                if std < MIN_RELATIVE_STD * abs(m.value):
                    raise InputError(f"--noise {figure}={floors[figure]}: below {MIN_RELATIVE_STD:g} of the "
                                     f"measurement {m.value:g} at line {f.line} (no instrument resolves that finely)")
                m = replace(m, std=std, origin="floor")
            measured[figure] = m
        out.append(replace(f, measured=measured))
    return out


def _point(f):
    return (f.pressure_bar, tuple(sorted(f.launcher_values.items())), f.valve, f.exited == 0)


def _merged(group):
    """One measurement of the repeated rows' measurements ``group`` (each with a deviation)."""
    shots = sum(m.shots for m in group)
    mean = sum(m.shots * m.value for m in group) / shots
    stated = math.sqrt(sum(m.shots * m.std ** 2 for m in group) / shots)
    spread = math.sqrt(sum(m.shots * (m.value - mean) ** 2 for m in group) / (len(group) - 1))
    origins = {m.origin for m in group}
    origin = "repeats" if spread > stated else (origins.pop() if len(origins) == 1 else "floor")
    return Measurement(mean, max(stated, spread), shots, origin)


def merge_repeats(firings):
    """``(firings, notes)``: rows of one operating point merged into one firing (the first row's
    line; ``lines`` names them all) and a line per merge. Measurements need their deviations
    (:func:`with_noise` first) for the merged deviation; one without is kept at the mean, without."""
    groups = {}
    for f in firings:
        groups.setdefault(_point(f), []).append(f)
    out, notes = [], []
    for rows in groups.values():
        if len(rows) == 1:
            out.append(rows[0])
            continue
        measured = {}
        for figure in MEASURABLE:
            group = [r.measured[figure] for r in rows if figure in r.measured]
            if len(group) == 1:
                measured[figure] = group[0]
            elif group and all(m.std is not None for m in group):
                measured[figure] = _merged(group)
            elif group:
                shots = sum(m.shots for m in group)
                measured[figure] = Measurement(sum(m.shots * m.value for m in group) / shots, None, shots)
        exited = 0 if rows[0].exited == 0 else (1 if any(r.exited == 1 for r in rows) else None)
        lines = tuple(r.line for r in rows)
        out.append(replace(rows[0], measured=measured, exited=exited, lines=lines))
        shots = max((m.shots for m in measured.values()), default=len(rows))
        where = ", ".join(map(str, lines[:-1])) + f" and {lines[-1]}"
        notes.append(f"lines {where} are one operating point ({rows[0].pressure_bar:g} bar"
                     + (", the same valve and launcher values" if rows[0].valve or rows[0].launcher_values else "")
                     + "): merged into one firing" + (f" of {shots} shots" if measured else " (did not exit)"))
    return out, notes


def prepare(firings, noise=None):
    """``(firings, notes, floors)``: the firings as the fit takes them, every measurement with its
    deviation (:func:`with_noise`) and repeated rows merged (:func:`merge_repeats`)."""
    floors = parse_noise(noise)
    merged, notes = merge_repeats(with_noise(firings, floors))
    return merged, notes, floors
