"""Write examples/test_firings.csv: a synthetic test campaign for the calibration's worked example.

The "true" launcher is the embedded defaults with A_max = 50 mm2 and a Coulomb friction of 600 N;
each firing's mean speed and peak chamber pressure are the model's plus normal noise of the mean
of its shots (seeded, so the file is the same every run). One firing at 600 m is recorded as a
vehicle that stayed in the tube (the true launcher's does: followed past its stalls, it comes to rest
for good). Run: python tools/make_example_firings.py
"""
from pathlib import Path

import numpy as np

from tpk_opt import Launcher, simulate
from tpk_opt.config.environment import depth_to_pressure_bar

TRUTH = {"valve_area_max_mm2": 50.0, "friction_force_n": 600.0}
#: depth [m], charge [bar], air temperature [K], vehicle mass [kg], motor steps, shots
FIRINGS = [(15, 220, 291.0, 20.0, 1800, 3), (30, 215, 288.5, 20.1, 1200, 3), (50, 222, 286.0, 19.9, 900, 4),
           (80, 218, 284.0, 20.0, 400, 3), (120, 220, 283.5, 20.2, 0, 5), (160, 210, 283.0, 20.0, 0, 3),
           (40, 205, 293.0, 21.5, 1000, 2), (100, 225, 285.0, 19.5, 200, 3)]
SPEED_STD, PRESSURE_STD = 0.15, 0.6


def main():
    la = Launcher.default()
    true = la.replace(**TRUTH)
    rng = np.random.default_rng(2026)
    lines = ["# Synthetic test campaign (tools/make_example_firings.py): the defaults with A_max = 50 mm2 and",
             "# 600 N of friction, measured with noise; speeds by chronograph (mean and std of the shots), peak",
             "# chamber pressure by a transducer. The last firing stayed in the tube.",
             "depth_m,cylinder_pressure_bar,air_temperature_k,vehicle_mass_kg,motor_steps,shots,"
             "exit_speed_mps,exit_speed_mps_std,peak_pressure_bar,peak_pressure_bar_std,exited"]
    for depth, charge, temp, mass, steps, shots in FIRINGS:
        launcher = true.replace(cylinder_pressure_bar=charge, air_temperature_k=temp, vehicle_mass_kg=mass)
        r = simulate(launcher, float(depth_to_pressure_bar(depth, *la.sea)), float(launcher.area_at_steps_mm2(steps)))
        v = r.exit_speed_mps + rng.normal(0, SPEED_STD / np.sqrt(shots))
        p = r.peak_pressure_bar + rng.normal(0, PRESSURE_STD / np.sqrt(shots))
        lines.append(f"{depth},{charge},{temp},{mass},{steps},{shots},{v:.3f},{SPEED_STD},{p:.2f},{PRESSURE_STD},1")
    stuck = float(depth_to_pressure_bar(600, *la.sea))
    assert not simulate(true, stuck).success
    lines.append("600,220,283.0,20.0,0,1,,,,,0")
    path = Path(__file__).resolve().parents[1] / "examples" / "test_firings.csv"
    path.write_text("\n".join(lines) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
