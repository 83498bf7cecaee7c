"""tpk-opt table --workers N: the rows solved in worker processes are the rows solved in one."""
import numpy as np
import pytest

from tpk_opt import build_table
from tpk_opt.core.errors import InputError
from tpk_opt.tables import row_workers
from tpk_opt.tables.table import validate_workers


@pytest.mark.slow  # CI's budget: the default suite runs in 2 minutes
def test_the_workers_table_is_the_one_process_table(launcher, monkeypatch):
    """Depths 10, 40, 70, 98 m (rows inserted where the carrier would miss: batches of several depths
    at the requested grid and the first levels): the same depths, steps and statuses, and the figures
    to 1e-9 (IPOPT warm-starts a row from its neighbours in its batch, and a worker's batch is every
    other depth), with every batch of two or more depths solved in the workers."""
    depths = [10.0, 40.0, 70.0, 98.0]
    one = build_table(launcher, depths_m=depths)
    runs = []
    solved_in_runs = row_workers.solved_in_runs

    def counted(solve, la, todo, robust):
        runs.append(len(todo))
        return solved_in_runs(solve, la, todo, robust)

    monkeypatch.setattr("tpk_opt.tables.refine.solved_in_runs", counted)
    shared = build_table(launcher, depths_m=depths, workers=2)
    assert max(runs) >= 2 and row_workers._POOL[0] is None  # batches went out; the pool ended with the build
    assert [(r["depth_m"], r["motor_steps"], r["status"]) for r in shared.rows] == [
        (r["depth_m"], r["motor_steps"], r["status"]) for r in one.rows]
    for a, b in zip(one.rows, shared.rows):
        for key in ("exit_speed_mps", "peak_overload_g", "optimal_area_mm2"):
            assert a[key] == pytest.approx(b[key], rel=1e-9)
    assert one.meta["grid"] == shared.meta["grid"]


@pytest.mark.parametrize("value", [0, -1, 1025, 2.5, True, "2"])
def test_a_bad_worker_count_is_refused(value):
    with pytest.raises(InputError, match=r"^workers = .*: must be a whole number in \[1, 1024\]"):
        validate_workers(value)


def test_a_numpy_worker_count_is_a_count():
    assert validate_workers(np.int64(3)) == 3


def test_the_cli_refuses_a_bad_worker_count_before_any_work(capsys, tmp_path):
    from tpk_opt.cli import main
    assert main(["table", "--workers", "0", "-o", str(tmp_path / "t.csv")]) == 2
    assert "argument --workers: 0: must be a whole number in [1, 1024]" in capsys.readouterr().err
    assert not (tmp_path / "t.csv").exists()
