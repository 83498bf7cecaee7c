"""Draw ``docs/readme_figure.png``, the README's figure: series 1 (valve fully open) beside series 2 (the
valve set per depth) of the embedded defaults, with the public API only. ``python tools/make_readme_figure.py``."""
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from tpk_opt import Launcher, build_table, plotting, series1, thesis_table1  # noqa: E402

OUT = Path(__file__).resolve().parent.parent / "docs" / "readme_figure.png"


def main():
    la = Launcher.default()
    fig, (left, right) = plt.subplots(1, 2, figsize=(12, 4.2), constrained_layout=True)
    plotting.plot_summary(series1(la), ax=left, thesis_rows=thesis_table1(), max_overload_g=la.max_overload_g,
                          title="valve fully open (series 1): over 70 g at 2-10 bar")
    plotting.plot_summary(build_table(la).rows, ax=right, max_overload_g=la.max_overload_g,
                          target_speed_mps=la.target_speed_mps,
                          title="valve set per depth (tpk-opt table): 18.9 m/s, under 70 g")
    fig.savefig(OUT, dpi=72)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
