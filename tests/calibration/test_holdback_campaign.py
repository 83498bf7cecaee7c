"""The worked holdback campaign of docs/calibration.md (examples/holdback_firings.csv, made by
tools/make_holdback_firings.py from the defaults with an 8 kN release force and 300 N of sliding
friction): a fit without the release force is a misfit, with it each 95 % interval holds the
launcher that made the firings, and --compare prefers the holdback."""
import json

import pytest
from conftest import run_cli as run

TRUTH = {"valve_area_max_mm2": 46.9351, "friction_force_n": 300.0, "release_force_n": 8000.0}
DATA = ["--data", "examples/holdback_firings.csv", "--fit", "valve_area_max_mm2", "--fit", "friction_force_n"]

pytestmark = pytest.mark.slow


@pytest.mark.extended  # 9 s; the misfit status itself is tested on smaller cases
def test_without_the_release_force_the_campaign_is_a_misfit(capsys):
    code, out, _ = run(capsys, "calibrate", *DATA, "--json", "-q")
    result = json.loads(out)
    assert code == 1 and result["status"] == "misfit" and result["chi2"] > 1000


@pytest.mark.extended  # CI's budget (10 minutes): -m extended
def test_with_the_release_force_every_interval_holds_the_truth(capsys):
    code, out, _ = run(capsys, "calibrate", *DATA, "--fit", "release_force_n", "--json", "-q")
    result = json.loads(out)
    assert code == 0 and result["status"] == "ok" and result["chi2"] < result["dof"] * 1.5
    for key, truth in TRUTH.items():
        low, high = result["ci95"][key]
        assert low < truth < high, key


@pytest.mark.extended  # 21 s: two variants fitted
def test_compare_prefers_the_holdback(capsys):
    code, out, _ = run(capsys, "calibrate", *DATA, "--compare", "ideal,holdback", "--json", "-q")
    rows = {v["name"]: v for v in json.loads(out)["variants"]}
    assert code == 0 and rows["holdback"]["aic"] < rows["ideal"]["aic"] - 100
