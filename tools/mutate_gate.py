"""Mutation test of the gate: named semantic mutations, one at a time, against the gate's tests.

Each mutation is one exact text replacement in one file of the gate (``tpk_opt/gate/``) or of
the code it shares with the table builder (the tolerance box, the status rules' margins, the
carrier's interpolation). The script copies the repository (without ``.git``) to a temporary
directory, checks that the copy's ``tpk_opt`` is the one imported there, runs the gate's tests on
the unmutated copy (a test that already fails there is reported and deselected), then applies each
mutation in turn to the copy, runs the tests (``-x -q -n 2``) and restores the file. A mutant is
*killed* when the tests fail, *survived* when they pass. A mutation that cannot change what the
gate decides is listed with ``equivalent=`` and its reason; any other survivor makes the exit
status 1.

Usage (from the repository root, in the project's environment)::

    python tools/mutate_gate.py              # every mutant (about 15-30 minutes on 2 cores)
    python tools/mutate_gate.py --list       # the mutants
    python tools/mutate_gate.py NAME ...     # only these

Standard library only.
"""
import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

#: The gate's tests, the fast boundary tests first (``-x`` stops at the first failure).
TEST_FILES = ("tests/gate/test_path.py", "tests/gate/test_cells.py", "tests/gate/test_gate_thresholds.py",
              "tests/gate/test_search_no_exit.py", "tests/gate/test_check.py",
              "tests/tables/test_robust.py", "tests/config/test_tolerances.py", "tests/gate/test_gate_claims.py",
              "tests/gate/test_no_safe_setting.py")


@dataclass(frozen=True)
class Mutant:
    name: str
    path: str
    old: str
    new: str
    equivalent: str = ""  # why the mutation cannot change a verdict (empty: it must be killed)


MUTANTS = (
    # --- check.py: the limits
    Mutant("overload-limit+0.5g", "tpk_opt/gate/check.py", "pt.peak_overload_g > sim.n_max:",
           "pt.peak_overload_g > sim.n_max + 0.5:"),
    Mutant("overload-limit+3g", "tpk_opt/gate/check.py", "pt.peak_overload_g > sim.n_max:",
           "pt.peak_overload_g > sim.n_max + 3:"),
    Mutant("overload-limit+9g", "tpk_opt/gate/check.py", "pt.peak_overload_g > sim.n_max:",
           "pt.peak_overload_g > sim.n_max + 9:"),
    Mutant("overload-limit-flipped", "tpk_opt/gate/check.py", "pt.peak_overload_g > sim.n_max:",
           "pt.peak_overload_g < sim.n_max:"),
    Mutant("robust-limit+0.5g", "tpk_opt/gate/check.py", "elif worst > sim.n_max:", "elif worst > sim.n_max + 0.5:"),
    Mutant("robust-limit-flipped", "tpk_opt/gate/check.py", "elif worst > sim.n_max:", "elif worst < sim.n_max:"),
    Mutant("default-limit-ignored", "tpk_opt/gate/check.py",
           "n_max = float(launcher.max_overload_g if max_overload_g is None else max_overload_g)",
           "n_max = float(launcher.max_overload_g if max_overload_g is None else launcher.max_overload_g)"),
    Mutant("stated-worst-tol-x2", "tpk_opt/gate/check.py", "abs(stated - worst) > STATED_OVERLOAD_TOL_G",
           "abs(stated - worst) > 2 * STATED_OVERLOAD_TOL_G"),
    Mutant("default-speed-tol-0.115", "tpk_opt/gate/check.py", "speed_tol_mps: float = 0.1,",
           "speed_tol_mps: float = 0.115,"),
    Mutant("speed-judge-tol-x1.15", "tpk_opt/gate/check.py", "if exits and miss <= speed_tol:",
           "if exits and miss <= 1.15 * speed_tol:"),
    Mutant("speed-judge-no-target-claim", "tpk_opt/gate/check.py", "    if claims_target and exits:\n",
           "    if False:\n"),
    Mutant("resim-safe-limit+0.5g", "tpk_opt/gate/resimulator.py", "res.peak_overload_g > self.n_max:",
           "res.peak_overload_g > self.n_max + 0.5:"),
    Mutant("resim-safe-robust+0.5g", "tpk_opt/gate/resimulator.py",
           "self.worst(pressure, steps, temperature)[0] <= self.n_max",
           "self.worst(pressure, steps, temperature)[0] <= self.n_max + 0.5",
           equivalent="Resimulator.safe is not called by the gate (its search uses gate.search._Samples.safe, "
                      "mutated separately); only tests call it, as an oracle, and none with robust=True"),
    Mutant("best-beat-tol-x1.5", "tpk_opt/gate/check.py", "beat = miss - speed_tol if exits else math.inf",
           "beat = miss - 1.5 * speed_tol if exits else math.inf"),
    Mutant("no-exit-beat-target", "tpk_opt/gate/check.py", "beat = miss - speed_tol if exits else math.inf",
           "beat = miss - speed_tol if exits else v_t - speed_tol"),
    Mutant("corners-skipped-for-rows", "tpk_opt/gate/check.py",
           "    if fired and sim.robust:\n", "    if fired and sim.robust and row is None:\n"),
    # --- gate/claims.py: stated figures and status rules
    Mutant("stated-overload-tol-2g", "tpk_opt/gate/claims.py", "STATED_OVERLOAD_TOL_G = 0.05",
           "STATED_OVERLOAD_TOL_G = 2"),
    Mutant("stated-speed-tol-x2", "tpk_opt/gate/claims.py", "STATED_SPEED_TOL_MPS = 0.01",
           "STATED_SPEED_TOL_MPS = 0.02"),
    Mutant("stated-pressure-tol-x2", "tpk_opt/gate/claims.py", "STATED_PRESSURE_TOL_BAR = 0.05",
           "STATED_PRESSURE_TOL_BAR = 0.1"),
    Mutant("stated-time-tol-x2", "tpk_opt/gate/claims.py", "STATED_TIME_TOL_S = 1e-4", "STATED_TIME_TOL_S = 2e-4"),
    Mutant("stated-one-sided", "tpk_opt/gate/claims.py", "elif abs(stated - actual) > tol:",
           "elif stated - actual > tol:"),
    Mutant("status-ok-tol-x2", "tpk_opt/gate/claims.py",
           "if abs(miss) > SPEED_TOLERANCE_MPS + STATED_SPEED_TOL_MPS:",
           "if abs(miss) > 2 * SPEED_TOLERANCE_MPS + STATED_SPEED_TOL_MPS:"),
    Mutant("short-of-target-loosened", "tpk_opt/gate/claims.py", "short = [] if v < ctx.v_t else",
           "short = [] if v < ctx.v_t + 0.05 else"),
    Mutant("overload-limited-no-margin", "tpk_opt/gate/claims.py",
           "_safe(more_open, ctx.n_max - OVERLOAD_MARGIN_G)", "_safe(more_open, ctx.n_max)"),
    Mutant("no-exit-open-valve-unchecked", "tpk_opt/gate/claims.py",
           "    if fully_open.success:\n", "    if False:\n"),
    Mutant("no-exit-closed-anywhere", "tpk_opt/gate/claims.py", "    if steps != ctx.top:\n", "    if False:\n"),
    Mutant("no-exit-open-valve-limit-unchecked", "tpk_opt/gate/claims.py",
           "if fully_open.peak_overload_g <= ctx.n_max - OVERLOAD_MARGIN_G:", "if False:"),
    Mutant("no-exit-no-margin", "tpk_opt/gate/claims.py",
           "fully_open.peak_overload_g <= ctx.n_max - OVERLOAD_MARGIN_G:", "fully_open.peak_overload_g <= ctx.n_max:"),
    Mutant("overload-limited-wrong-neighbour", "tpk_opt/gate/claims.py",
           "more_open = ctx.launch_at(steps - 1) if steps > 0 else None",
           "more_open = ctx.launch_at(steps + 1) if steps > 0 else None"),
    Mutant("robust-limited-margin-x10", "tpk_opt/gate/claims.py",
           "if worst <= ctx.n_max - OVERLOAD_MARGIN_G:", "if worst <= ctx.n_max - 10 * OVERLOAD_MARGIN_G:"),
    Mutant("closure-limited-and-to-or", "tpk_opt/gate/claims.py",
           "if v <= ctx.v_t and launch.peak_overload_g <= ctx.n_max:",
           "if v <= ctx.v_t or launch.peak_overload_g <= ctx.n_max:"),
    Mutant("quantisation-tol-x3", "tpk_opt/gate/claims.py",
           "< abs(v - ctx.v_t) - STATED_SPEED_TOL_MPS", "< abs(v - ctx.v_t) - 3 * STATED_SPEED_TOL_MPS"),
    Mutant("speed-limited-tol-x3", "tpk_opt/gate/claims.py",
           "better = other.exit_speed_mps > v + STATED_SPEED_TOL_MPS",
           "better = other.exit_speed_mps > v + 3 * STATED_SPEED_TOL_MPS"),
    Mutant("no-safe-setting-anywhere", "tpk_opt/gate/claims.py", "    if ctx.top != steps:\n", "    if False:\n"),
    Mutant("no-safe-setting-own-steps-unchecked", "tpk_opt/gate/claims.py",
           "if exits and launch.peak_overload_g <= ctx.n_max:", "if False:"),
    Mutant("no-safe-setting-search-unchecked", "tpk_opt/gate/claims.py",
           '"the safe settings", ctx.v_t, steps, nominal=True)', '"the safe settings", 0.0, steps, nominal=True)'),
    Mutant("robust-infeasible-unchecked", "tpk_opt/gate/claims.py",
           "        return _robust_infeasible_violations(steps, ctx)\n", "        return []\n"),
    Mutant("target-met-unchecked", "tpk_opt/gate/claims.py",
           "SPEED_TOLERANCE_MPS - TARGET_MET_SLACK_MPS, steps, margin_g", "0.0, steps, margin_g"),
    Mutant("target-met-slack-x50", "tpk_opt/gate/claims.py", "TARGET_MET_SLACK_MPS = 1e-4",
           "TARGET_MET_SLACK_MPS = 5e-3"),
    Mutant("neighbour-safe-limit+0.5g", "tpk_opt/gate/claims.py",
           "return launch is not None and launch.success and launch.peak_overload_g <= n_max",
           "return launch is not None and launch.success and launch.peak_overload_g <= n_max + 0.5"),
    # --- gate/search.py: the gate's own search for the best safe setting
    Mutant("slope-factor-1", "tpk_opt/gate/search.py", "SLOPE_FACTOR = 2.0", "SLOPE_FACTOR = 1.0",
           equivalent="a safety margin, not a rule: on every launcher tested a factor of 1 already finds the "
                      "best setting (the secants of these smooth figures bound their slopes); slope-factor-0.5 "
                      "is killed, so the tests do see the factor; see the comment at SLOPE_FACTOR"),
    Mutant("slope-factor-0.5", "tpk_opt/gate/search.py", "SLOPE_FACTOR = 2.0", "SLOPE_FACTOR = 0.5"),
    Mutant("resolution-x10", "tpk_opt/gate/search.py", "RESOLUTION_MPS = 0.005", "RESOLUTION_MPS = 0.05"),
    Mutant("search-prunes-under-limit", "tpk_opt/gate/search.py", "if n_lo > s.sim.n_max:",
           "if n_lo > s.sim.n_max - 5:"),
    Mutant("search-safe-limit+0.5g", "tpk_opt/gate/search.py",
           "if not (self.v[k] > 0 and self.n[k] <= self.sim.n_max):",
           "if not (self.v[k] > 0 and self.n[k] <= self.sim.n_max + 0.5):"),
    Mutant("search-no-splitting", "tpk_opt/gate/search.py", "        if not open_intervals:\n            break",
           "        if True:\n            break"),
    Mutant("bounded-points-no-splitting", "tpk_opt/gate/search.py", "            if exceeds(bounds):",
           "            if False:"),
    Mutant("search-no-exit-ruled-out", "tpk_opt/gate/search.py",
           "if _range(s.x[a], s.x[b], _local(sx, i), h)[1] < 1.0:",
           "if True:"),
    Mutant("target-met-no-margin", "tpk_opt/gate/claims.py", "steps, margin_g=OVERLOAD_MARGIN_G)",
           "steps, margin_g=0.0)"),
    # --- the carrier's path between rows (the default check's bound)
    Mutant("path-no-step-jump", "tpk_opt/gate/path.py", "    jump_n, jump_v = step_effects(f, d_a, d_b)",
           "    jump_n, jump_v = 0.0, 0.0"),
    Mutant("path-no-slope", "tpk_opt/gate/path.py", "slope = SLOPE_FACTOR * max(abs(", "slope = 0 * max(abs("),
    Mutant("path-no-splitting", "tpk_opt/gate/path.py", "        if not split:\n", "        if True:\n"),
    # --- inside the cells of a 2-D table (the default check's bound there)
    Mutant("cells-no-step-jump", "tpk_opt/gate/cells.py",
           "else tuple(SLOPE_FACTOR * e for e in cell.step_effects())", "else (0.0, 0.0)"),
    Mutant("cells-no-slope", "tpk_opt/gate/cells.py", "half = 0.5 * SLOPE_FACTOR * (", "half = 0 * SLOPE_FACTOR * ("),
    Mutant("cells-no-splitting", "tpk_opt/gate/cells.py", "        if holds:\n            continue\n        counts =",
           "        if True:\n            continue\n        counts ="),
    Mutant("cells-no-treads", "tpk_opt/gate/cells.py", "            _bound_treads(cell, d0, d1, t0, t1)\n",
           "            pass\n"),
    Mutant("cells-tread-no-splitting", "tpk_opt/gate/cells.py", "        if holds or (i1 - i0 < 2 and not along):",
           "        if True:"),
    Mutant("cells-tread-first-slopes-ignored", "tpk_opt/gate/cells.py",
           "    todo = [(i0, i1, 0, S_UNIT, first) for i0, i1 in zip(ends, ends[1:])]",
           "    todo = [(i0, i1, 0, S_UNIT, (None, None)) for i0, i1 in zip(ends, ends[1:])]"),
    Mutant("cells-first-slopes-ignored", "tpk_opt/gate/cells.py",
           "    todo = [(cell.d_a, cell.d_b, cell.t_a, cell.t_b, first)]",
           "    todo = [(cell.d_a, cell.d_b, cell.t_a, cell.t_b, (None, None))]"),
    # --- shared with the builder: the carrier's rule, the tolerance box, the margin
    Mutant("carrier-off-by-one", "tpk_opt/config/carrier.py",
           "num, span = (steps_b - steps_a) * (x - x_a), x_b - x_a",
           "num, span = (steps_b - steps_a) * (x - x_a + 1), x_b - x_a"),
    Mutant("carrier-round-down", "tpk_opt/config/carrier.py", "return (2 * num + den) // (2 * den)",
           "return num // den"),
    Mutant("box-discharge-half-width-halved", "tpk_opt/config/tolerances.py",
           'corner[si] = (centre + sign * launcher.tolerance(field)) * factor',
           'corner[si] = (centre + sign * launcher.tolerance(field)'
           ' * (0.5 if field == "discharge_coefficient" else 1.0)) * factor'),
    Mutant("box-temperature-nominal-ignored", "tpk_opt/config/tolerances.py",
           "launcher.air_temperature_k if air_temperature_k is None else air_temperature_k",
           "launcher.air_temperature_k"),
    Mutant("step-range-one-sided", "tpk_opt/config/tolerances.py", "for d in (-tolerance, 0, tolerance)",
           "for d in (0, tolerance)"),
    Mutant("overload-margin-0", "tpk_opt/core/status.py", "OVERLOAD_MARGIN_G = 0.01", "OVERLOAD_MARGIN_G = 0.0"),
)


def copy_tree(dst):
    ignore = shutil.ignore_patterns(".git", ".venv", "__pycache__", "*.egg-info", ".pytest_cache", ".ruff_cache",
                                    "*.so", "build", "dist")
    shutil.copytree(ROOT, dst, ignore=ignore, symlinks=True)


def environment(copy):
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(copy)] + ([env["PYTHONPATH"]] if env.get("PYTHONPATH") else []))
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    return env


def check_import(copy, env):
    """The copy's tpk_opt is what the tests import (not the installed or editable one)."""
    out = subprocess.run([sys.executable, "-c", "import tpk_opt; print(tpk_opt.__file__)"], cwd=copy, env=env,
                         capture_output=True, text=True, check=True).stdout.strip()
    if Path(out).resolve().parent != (copy / "tpk_opt").resolve():
        sys.exit(f"mutate_gate: the copy's tpk_opt is not the one imported ({out})")
    return out


def pytest_cmd(copy, files, extra=()):
    """The gate's tests, the slow ones among them too (``-m "not extended"``: CI runs them in its second
    step; several of the search's and the no-safe-setting claims' tests are there)."""
    return [sys.executable, "-m", "pytest", "-q", "-n", "2", "-p", "no:cacheprovider", "-m", "not extended",
            "--rootdir", str(copy), *extra, *files]


def baseline(copy, env, files):
    """Node ids of the tests that fail on the unmutated copy (to deselect), and the run's seconds."""
    t0 = time.monotonic()
    proc = subprocess.run(pytest_cmd(copy, files, ["-rf"]), cwd=copy, env=env, capture_output=True, text=True)
    failing = re.findall(r"^(?:FAILED|ERROR) (\S+)", proc.stdout, flags=re.M)
    if proc.returncode not in (0, 1) or (proc.returncode == 1 and not failing):
        sys.exit(f"mutate_gate: the unmutated tests did not run (exit {proc.returncode}):\n{proc.stdout[-3000:]}"
                 f"{proc.stderr[-2000:]}")
    return failing, time.monotonic() - t0


def run_mutant(copy, env, files, deselect, m):
    target = copy / m.path
    original = target.read_text()
    count = original.count(m.old)
    if count != 1:
        return "stale", 0.0, f"the text to replace occurs {count} times in {m.path}"
    t0 = time.monotonic()
    try:
        target.write_text(original.replace(m.old, m.new))
        extra = ["-x"] + [a for node in deselect for a in ("--deselect", node)]
        proc = subprocess.run(pytest_cmd(copy, files, extra), cwd=copy, env=env, capture_output=True, text=True)
    finally:
        target.write_text(original)
    seconds = time.monotonic() - t0
    if proc.returncode == 0:
        return "survived", seconds, ""
    first = re.search(r"^(?:FAILED|ERROR) (\S+)", proc.stdout, flags=re.M)
    return "killed", seconds, first.group(1) if first else f"exit {proc.returncode}"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("names", nargs="*", help="only these mutants")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    args = ap.parse_args(argv)
    names = {m.name for m in MUTANTS}
    unknown = [n for n in args.names if n not in names]
    if unknown:
        ap.error(f"unknown mutant(s): {', '.join(unknown)}")
    chosen = [m for m in MUTANTS if not args.names or m.name in args.names]
    if args.list:
        for m in chosen:
            print(f"{m.name:36} {m.path}" + (f"  (equivalent: {m.equivalent})" if m.equivalent else ""))
        return 0
    files = [f for f in TEST_FILES if (ROOT / f).exists()]
    with tempfile.TemporaryDirectory(prefix="mutate_gate_") as tmp:
        copy = Path(tmp) / "repo"
        copy_tree(copy)
        env = environment(copy)
        print(f"copy: {copy}; tpk_opt imported from {check_import(copy, env)}")
        print(f"tests: {' '.join(files)}")
        failing, seconds = baseline(copy, env, files)
        print(f"unmutated: {'all pass' if not failing else 'failing, deselected: ' + ' '.join(failing)} "
              f"({seconds:.0f} s)", flush=True)
        results = []
        for m in chosen:
            verdict, seconds, detail = run_mutant(copy, env, files, failing, m)
            results.append((m, verdict, seconds, detail))
            print(f"  {m.name:36} {verdict:8} {seconds:6.0f} s  {detail}", flush=True)
    print()
    print(f"{'mutant':36} {'result':8} {'seconds':>7}  note")
    bad = 0
    for m, verdict, seconds, detail in results:
        note = detail
        if verdict == "survived":
            note = f"equivalent: {m.equivalent}" if m.equivalent else "NOT KILLED"
            bad += not m.equivalent
        elif verdict == "stale":
            bad += 1
        print(f"{m.name:36} {verdict:8} {seconds:7.0f}  {note}")
    killed = sum(v == "killed" for _, v, _, _ in results)
    print(f"\n{killed}/{len(results)} killed, {sum(v == 'survived' for _, v, _, _ in results)} survived "
          f"({sum(bool(m.equivalent) for m, v, _, _ in results if v == 'survived')} equivalent), "
          f"{sum(v == 'stale' for _, v, _, _ in results)} stale")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
