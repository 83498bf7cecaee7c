"""Write examples/holdback_firings.csv: a synthetic campaign of a launcher with a holdback.

The "true" launcher is the embedded defaults with a holdback that lets the vehicle go at 8 kN of
net pressure force and 300 N of sliding friction. It is fired at
five charge pressures (120 to 220 bar) and three depths; each firing's mean exit speed and peak
chamber pressure are the model's plus normal noise of the mean of its shots (seeded, so the file is
the same every run). Fitted without ``release_force_n`` the campaign leaves a misfit well above the
shots' scatter; with it, one set of values matches every charge (docs/model.md, the holdback).
Run: python tools/make_holdback_firings.py
"""
from pathlib import Path

import numpy as np

from tpk_opt import Launcher, simulate
from tpk_opt.config.environment import depth_to_pressure_bar

TRUTH = {"release_force_n": 8000.0, "friction_force_n": 300.0}
#: charge [bar], depth [m], motor steps, shots
FIRINGS = [(charge, depth, steps, 3) for charge in (120, 145, 170, 195, 220)
           for depth, steps in ((10, 1600), (50, 900), (90, 300))]
SPEED_STD, PRESSURE_STD = 0.10, 0.30


def main():
    la = Launcher.default()
    true = la.replace(**TRUTH)
    rng = np.random.default_rng(44)
    lines = ["# Synthetic campaign with a holdback (tools/make_holdback_firings.py): the defaults with a latch",
             "# releasing at 8 kN and 300 N of sliding friction, fired at five charges and three depths;",
             "# speeds by chronograph (mean and std of the shots), peak chamber pressure by a transducer.",
             "depth_m,cylinder_pressure_bar,motor_steps,shots,exit_speed_mps,exit_speed_mps_std,"
             "peak_pressure_bar,peak_pressure_bar_std"]
    for charge, depth, steps, shots in FIRINGS:
        launcher = true.replace(cylinder_pressure_bar=float(charge))
        r = simulate(launcher, float(depth_to_pressure_bar(depth, *la.sea)), float(launcher.area_at_steps_mm2(steps)))
        v = r.exit_speed_mps + rng.normal(0, SPEED_STD / np.sqrt(shots))
        p = r.peak_pressure_bar + rng.normal(0, PRESSURE_STD / np.sqrt(shots))
        lines.append(f"{depth},{charge},{steps},{shots},{v:.3f},{SPEED_STD},{p:.2f},{PRESSURE_STD}")
    path = Path(__file__).resolve().parents[1] / "examples" / "holdback_firings.csv"
    path.write_text("\n".join(lines) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
