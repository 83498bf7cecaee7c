"""What optimize says matches what it found (issue 46): a row whose whole steps settle it with another
status than the continuous optimum says the row's status, and a row the scan settled after IPOPT
reports IPOPT's own status and iterations (it said "IPOPT", 0 iterations, while the message said
"Infeasible_Problem_Detected after 62 iterations")."""
import json

import pytest
from conftest import run_cli as run

pytestmark = pytest.mark.slow  # 3 s: the default suite's time


def _optimize(capsys, tmp_path, limit_g, pressure):
    config = tmp_path / "limit.toml"
    config.write_text(f"[mission]\nmax_overload_g = {limit_g}\n")
    code, out, _ = run(capsys, "optimize", "--pressure", pressure, "--config", config, "--json")
    return code, json.loads(out)


def test_a_limit_nothing_meets_is_do_not_fire_in_the_status_and_the_message(capsys, tmp_path):
    code, result = _optimize(capsys, tmp_path, 0.001, 5)
    assert code == 0 and result["status"] == "no-safe-setting"
    assert result["message"].startswith("no opening gets the vehicle out under the 0.001 g limit: do not fire")
    assert result["ipopt_status"] == "Infeasible_Problem_Detected" and result["ipopt_iterations"] > 0
    assert f"after {result['ipopt_iterations']} iterations" in result["message"]


def test_the_message_of_a_scan_settled_row_explains_its_own_status(capsys, tmp_path):
    code, result = _optimize(capsys, tmp_path, 30.0, 11)
    assert code == 0 and result["status"] == "speed-limited"
    assert result["message"].startswith("no safe opening reaches the target")
    assert "the continuous optimum: overload-limited, the overload limit 30.0 g binds" in result["message"]
