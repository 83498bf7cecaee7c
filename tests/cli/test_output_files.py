"""Every output file goes through one safe writer (tpk_opt.core.outfile): regular files only, symlinks
followed, no temporary file left, every failure one line and exit 2 (the adversarial cases are
built in a temporary directory; the device case is a FIFO, never a real device)."""
import errno
import os
import re
import stat

import pytest
from conftest import run_cli as run

from tpk_opt.core import outfile
from tpk_opt.core.errors import OutputError


@pytest.fixture(scope="module")
def small_table(launcher, tmp_path_factory):
    """A two-row table file (quick to build, independent of the shipped one)."""
    from tpk_opt import build_table

    path = tmp_path_factory.mktemp("table") / "t.csv"
    build_table(launcher, pressures_bar=[5.0, 6.0]).write(path)
    return path


def _listing(directory):
    return sorted(p.name for p in directory.iterdir())


# ---------------------------------------------------------------- the writer itself
def test_writes_text_and_bytes_atomically_with_plain_open_permissions(tmp_path):
    new = outfile.write_file(tmp_path / "a.txt", "grüße\n")
    assert new == (tmp_path / "a.txt").resolve() and new.read_bytes() == "grüße\n".encode()
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(new.stat().st_mode) == 0o666 & ~umask
    new.chmod(0o640)
    outfile.write_file(new, b"\x89PNG")
    assert new.read_bytes() == b"\x89PNG" and stat.S_IMODE(new.stat().st_mode) == 0o640  # mode kept
    assert _listing(tmp_path) == ["a.txt"]


@pytest.mark.parametrize("make, kind", [
    (lambda p: os.mkfifo(p), "a FIFO (named pipe), not a regular file"),
    (lambda p: p.mkdir(), "a directory, not a regular file"),
])
def test_refuses_a_fifo_or_a_directory_and_leaves_it(tmp_path, make, kind):
    target = tmp_path / "out.csv"
    make(target)
    before = target.lstat()
    with pytest.raises(OutputError, match="^" + re.escape(f"path = '{target}': {kind}: refused")):
        outfile.write_file(target, "x")
    after = target.lstat()
    assert (after.st_ino, after.st_mode) == (before.st_ino, before.st_mode) and _listing(tmp_path) == ["out.csv"]


def test_a_symlink_is_followed_and_kept(tmp_path):
    real = tmp_path / "real.csv"
    real.write_text("old\n")
    link = tmp_path / "link.csv"
    link.symlink_to("real.csv")
    assert outfile.write_file(link, "new\n") == real.resolve()
    assert link.is_symlink() and os.readlink(link) == "real.csv" and real.read_text() == "new\n"
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    (tmp_path / "to_pipe").symlink_to(fifo)
    with pytest.raises(OutputError, match="a FIFO"):
        outfile.write_file(tmp_path / "to_pipe", "x")
    (tmp_path / "dangling").symlink_to(tmp_path / "missing")
    with pytest.raises(OutputError, match="a symlink to a missing file"):
        outfile.write_file(tmp_path / "dangling", "x")
    assert not (tmp_path / "missing").exists()


@pytest.mark.parametrize("error", [OSError(errno.ENOSPC, "No space left on device"), KeyboardInterrupt()])
def test_a_failed_write_leaves_the_old_file_and_no_temporary(tmp_path, monkeypatch, error):
    target = tmp_path / "t.csv"
    target.write_text("old\n")

    def failing_write(fd, data):
        raise error

    monkeypatch.setattr(outfile.os, "write", failing_write)
    if isinstance(error, OSError):
        with pytest.raises(OutputError, match=re.escape(f"path = '{target}': cannot write (No space left on device)")):
            outfile.write_file(target, "new\n")
    else:
        with pytest.raises(KeyboardInterrupt):
            outfile.write_file(target, "new\n")
    assert _listing(tmp_path) == ["t.csv"] and target.read_text() == "old\n"


def test_a_read_only_file_system_is_one_line(tmp_path, monkeypatch):
    def read_only(src, dst):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(outfile.os, "replace", read_only)
    with pytest.raises(OutputError, match=r"cannot write \(Read-only file system\)"):
        outfile.write_file(tmp_path / "t.csv", "x")
    assert _listing(tmp_path) == []


def test_a_missing_or_unwritable_directory_is_refused_before_writing(tmp_path, monkeypatch):
    with pytest.raises(OutputError, match="does not exist"):
        outfile.check_target(tmp_path / "no" / "t.csv")
    monkeypatch.setattr(outfile.os, "access", lambda path, mode: False)
    with pytest.raises(OutputError, match="permission denied"):
        outfile.check_target(tmp_path / "t.csv")


# ---------------------------------------------------------------- every command's output
def _fifo(tmp_path, name):
    path = tmp_path / name
    os.mkfifo(path)
    return path


@pytest.mark.parametrize("argv, flag", [
    (["table", "--pressures", "5:6:1", "-o", "{target}"], "-o"),
    (["report", "{table}", "-o", "{target}"], "-o"),
    (["export", "{table}", "-o", "{target}"], "-o"),
    (["schedule", "--pressure", "6", "--max-rate-deg-s", "300", "-o", "{target}"], "-o"),
    (["montecarlo", "--pressure", "6", "--samples", "10", "--samples-out", "{target}"], "--samples-out"),
    (["design", "--free", "stroke_m", "--minimize", "stroke_m", "-o", "{target}"], "-o"),
    (["design", "--free", "stroke_m", "--minimize", "stroke_m", "--config-out", "{target}"], "--config-out"),
])
def test_a_fifo_as_output_is_refused_before_any_work(capsys, tmp_path, small_table, argv, flag):
    target = _fifo(tmp_path, "out")
    argv = [a.format(target=target, table=small_table) for a in argv]
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1, err
    assert f"argument {flag}: '{target}': a FIFO (named pipe), not a regular file: refused" in err
    assert stat.S_ISFIFO(target.lstat().st_mode) and _listing(tmp_path) == ["out"]


@pytest.mark.parametrize("argv, flag", [
    (["table", "--pressures", "5:6:1", "-o", "{target}"], "-o"),
    (["export", "{table}", "-o", "{target}"], "-o"),
    (["export", "{table}", "--format", "json", "-o", "{target}"], "-o"),
    (["schedule", "--pressure", "6", "--max-rate-deg-s", "300", "-o", "{target}"], "-o"),
    (["montecarlo", "--pressure", "6", "--samples", "10", "--samples-out", "{target}"], "--samples-out"),
])
def test_a_full_disk_is_one_line_and_exit_2_and_leaves_no_temporary(capsys, tmp_path, monkeypatch, small_table, argv,
                                                                    flag):
    def full(fd, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    target = tmp_path / "out"
    monkeypatch.setattr(outfile.os, "write", full)
    code, out, err = run(capsys, *[a.format(target=target, table=small_table) for a in argv], "-q")
    assert code == 2, err
    assert err.strip().splitlines()[-1] == (f"tpk-opt {argv[0]}: argument {flag}: '{target}': cannot write (No space "
                                            "left on device)")
    assert _listing(tmp_path) == []


def test_devices_and_sockets_are_named_by_their_kind():
    # the modes alone: no real device is touched
    assert outfile._not_regular(stat.S_IFCHR | 0o666) == "a character device"  # /dev/full, /dev/null
    assert outfile._not_regular(stat.S_IFBLK | 0o660) == "a block device"
    assert outfile._not_regular(stat.S_IFSOCK | 0o777) == "a socket"
    assert outfile._not_regular(stat.S_IFREG | 0o644) is None


def test_a_full_disk_leaves_no_partial_png_and_one_line(capsys, tmp_path, monkeypatch):
    def full(fd, data):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(outfile.os, "write", full)
    plots = tmp_path / "plots"
    code, out, err = run(capsys, "simulate", "--pressure", "6", "--plot", plots)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "argument --plot:" in err
    assert "No space left on device" in err and _listing(plots) == []


def test_the_report_through_a_symlink_replaces_its_target(capsys, tmp_path, small_table):
    real = tmp_path / "real.html"
    real.write_text("old")
    (tmp_path / "report.html").symlink_to(real)
    code, out, err = run(capsys, "report", small_table, "-o", tmp_path / "report.html", "-q")
    assert code == 0, err
    assert (tmp_path / "report.html").is_symlink() and real.read_text().startswith("<!DOCTYPE html>")
    assert _listing(tmp_path) == ["real.html", "report.html"]


def test_the_plotted_launches_of_a_2d_table_are_at_each_rows_temperature():
    """``table --plot`` draws each row's own launch: a 2-D row at its air temperature (at the
    launcher's default temperature the cold row would show 19.1 m/s instead of its 18.9)."""
    from tpk_opt import Launcher, build_table
    from tpk_opt.cli.tables import _row_launches

    la = Launcher.default()
    table = build_table(la, pressures_bar=[2.0], temperatures_k=[278.15, 308.15], refine=False)
    for row, launch in zip(table.rows, _row_launches(la, table)):
        assert launch.exit_speed_mps == pytest.approx(row["exit_speed_mps"], abs=1e-3)


@pytest.mark.parametrize("target, fragment", [
    ("afile", "is a file, not a directory"),
    ("afile/sub", "cannot create"),
])
def test_plot_onto_a_file_or_under_one_is_refused_before_any_work(capsys, tmp_path, target, fragment):
    (tmp_path / "afile").write_text("x")
    code, _, err = run(capsys, "simulate", "--pressure", "5", "--plot", str(tmp_path / target))
    assert code == 2 and fragment in err and "permission" not in err, err
