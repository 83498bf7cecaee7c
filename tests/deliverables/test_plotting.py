"""Plot functions, headless (Agg): figures with the expected axes, labels and data."""
import matplotlib

matplotlib.use("Agg")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from tpk_opt import build_table, series1, series1_launches, thesis_table1, valve_of  # noqa: E402
from tpk_opt.cli import main  # noqa: E402
from tpk_opt.deliverables import plotting


@pytest.fixture(scope="module")
def launches(launcher):
    return series1_launches(launcher, [2.0, 11.0])


@pytest.fixture(scope="module")
def small_table(launcher):
    return build_table(launcher, pressures_bar=[2.0, 6.0, 11.0], refine=False)


def test_histories(launches, launcher):
    fig, axes = plotting.plot_histories(launches, max_overload_g=70.0, labels=["a", "b"])
    assert len(axes) == 6
    labels = [ax.get_ylabel() for ax in axes]
    assert labels == ["cylinder pressure P1 [bar]", "chamber pressure P2 [bar]", "mass flow [kg/s]",
                      "travel x [m]", "speed v [m/s]", "acceleration [g]"]
    assert axes[-1].get_xlabel() == "time [ms]"
    lines = axes[4].get_lines()
    assert len(lines) == 2 and lines[0].get_label() == "a"
    assert np.isclose(lines[0].get_ydata()[-1], launches[0].exit_speed_mps)
    limit = [ln for ln in axes[5].get_lines() if ln.get_label() == "limit 70 g"]
    assert limit and limit[0].get_ydata()[0] == 70.0


def test_histories_into_given_axes(launches):
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(2, 3)
    out_fig, out_axes = plotting.plot_histories(launches[0], axes=axes)
    assert out_fig is fig and len(out_axes[0].get_lines()) == 1


def test_summary_with_seed(launcher):
    rows = series1(launcher, launches=series1_launches(launcher))
    fig, (ax, ax2) = plotting.plot_summary(rows, thesis_rows=thesis_table1(), max_overload_g=70.0)
    assert ax.get_xlabel() == "outboard pressure [bar]"
    assert ax.get_ylabel() == "exit speed [m/s]" and ax2.get_ylabel() == "peak overload [g]"
    labels = [ln.get_label() for ln in ax.get_lines() + ax2.get_lines()]
    assert "exit speed (thesis Table 1)" in labels and "peak overload (model)" in labels


def test_valve_and_table(launcher, small_table):
    fig, ax = plotting.plot_valve_characteristic(valve_of(launcher), small_table)
    assert ax.get_xlabel() == "ball rotation from fully open [deg]" and ax.get_ylabel() == "flow area [mm²]"
    assert len(ax.collections[0].get_offsets()) == 3
    fig, (ax, ax2) = plotting.plot_table(small_table)
    assert ax.get_xlabel() == "depth [m]" and ax2.get_ylabel() == "motor steps from fully open [-]"
    # the steps axis is the angle axis divided by the step angle
    assert np.isclose(ax2.get_ylim()[1], ax.get_ylim()[1] / small_table.meta["motor"]["deg_per_step"])
    assert any("valve-limited" in ln.get_label() for ln in ax.get_lines())


def test_only_plotting_and_cli_know_matplotlib():
    from pathlib import Path
    package = Path(plotting.__file__).parents[1]
    users = sorted(str(p.relative_to(package)) for p in package.rglob("*.py") if "import matplotlib" in p.read_text())
    assert users == ["cli/_common.py", "deliverables/calibration_plots.py", "deliverables/check_plots.py",
                     "deliverables/figure_layout.py", "deliverables/plotting.py"]


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_cli_plot_dirs(tmp_path, capsys):
    assert main(["simulate", "--pressure", "5", "--plot", str(tmp_path / "s")]) == 0
    assert main(["table", "--pressures", "4:5:1", "--plot", str(tmp_path / "t")]) == 0
    capsys.readouterr()
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == ["launch.png"]
    assert sorted(p.name for p in (tmp_path / "t").iterdir()) == [
        "lookup_table.png", "series2_histories.png", "series2_summary.png", "valve_characteristic.png"]
    assert (tmp_path / "s" / "launch.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_montecarlo_histograms(launcher):
    import matplotlib.pyplot as plt

    from tpk_opt import montecarlo

    runs = [montecarlo(launcher, 10.0, steps, 300, seed=2) for steps in (278, 400)]
    fig, ax = plotting.plot_montecarlo(runs, labels=["nominal", "closed more"])
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend[0].startswith(f"nominal: {100 * runs[0].fraction_over_limit:.2f} % over")
    assert legend[1].startswith("closed more: 0.00 % over") and legend[2] == "limit 70 g"
    assert len(ax.patches) == 2 and ax.get_xlabel() == "peak overload [g]"
    # a single run, labelled by its steps
    _, ax = plotting.plot_montecarlo(runs[0])
    assert ax.get_legend().get_texts()[0].get_text().startswith("278 steps:")
    plt.close("all")
