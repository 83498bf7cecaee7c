"""The holdback's keys: ``[launcher] release_force_n`` and its tolerance and law, read, validated and recorded."""
import pytest

from tpk_opt.config.params import Launcher
from tpk_opt.config.tolerances import corners, toleranced
from tpk_opt.core.errors import ConfigError


def test_the_release_force_is_read_from_the_launcher_section(tmp_path):
    path = tmp_path / "hold.toml"
    path.write_text("[launcher]\nrelease_force_n = 5000.0\n[tolerances]\nrelease_force_n = 500.0\n")
    la = Launcher.from_toml(path)
    assert la.release_force_n == 5000.0 and la.tolerance("release_force_n") == 500.0
    assert la.geometry.holdback and not Launcher.default().geometry.holdback
    assert Launcher.from_toml(_written(tmp_path, la.to_toml())) == la  # the TOML form reads back unchanged


def _written(tmp_path, text):
    path = tmp_path / "again.toml"
    path.write_text(text)
    return path


@pytest.mark.parametrize("changes, message", [
    (dict(release_force_n=-1.0), "launcher.release_force_n = -1.0: must be >= 0"),
    (dict(release_force_n=1e9), "launcher.release_force_n = 1000000000.0: outside the plausible range [0, 1e+08]"),
    (dict(release_force_n=100.0, tolerance_release_force_n=200.0),
     "tolerances.release_force_n = 200.0: the box -100 ... 300 leaves the valid range > 0.0"),
    (dict(release_force_n=100.0, uncertainty_release_force_n=50.0),
     "uncertainty.release_force_n = 50.0: a normal of this standard deviation about 100 reaches outside"),
])
def test_a_bad_release_force_is_refused_naming_its_key(changes, message):
    with pytest.raises(ConfigError, match=message.replace("(", r"\(").replace("[", r"\[").replace("+", r"\+")):
        Launcher.default().replace(**changes)


def test_the_release_force_joins_the_tolerance_box_only_when_toleranced():
    plain = Launcher.default()
    assert "release_force_n" not in [t.key for t in toleranced(plain)]
    boxed = plain.replace(release_force_n=5000.0, tolerance_release_force_n=1000.0)
    assert "release_force_n" in [t.key for t in toleranced(boxed)]
    box = corners(boxed)
    assert len(box) == 2 * len(corners(plain)) and {c["release_force_n"] for c in box} == {4000.0, 6000.0}
    # untoleranced, the corners leave it out: every corner's launch takes the launcher's own value
    assert all("release_force_n" not in c for c in corners(plain.replace(release_force_n=5000.0)))
