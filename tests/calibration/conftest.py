import pytest


@pytest.fixture(scope="session")
def table1_fit(launcher):
    """The default calibration: A_max and L fitted to the thesis's Table 1."""
    from tpk_opt.calibration.calibrate import calibrate

    return calibrate(launcher)
