"""Calling CasADi functions on arrays: ``call_columns`` evaluates column by column exactly as
``function.map(n)`` does, with maps built once per chunk size (not once per column count)."""
import casadi as ca
import numpy as np
import pytest

from tpk_opt.config.params import Launcher
from tpk_opt.core import backend
from tpk_opt.core.backend import COLUMN_CHUNKS, call_columns
from tpk_opt.model.dynamics import parameter_vector
from tpk_opt.model.launch_model import launch_model


@pytest.mark.parametrize("count", [1, 15, 16, 17, 401, 1087, 2838])
def test_call_columns_is_the_mapped_call_bit_for_bit(count):
    la = Launcher.default()
    model = launch_model(la)
    p = np.asarray(parameter_vector(la, 5e5, 30e-6), float)
    rng = np.random.default_rng(count)
    s = np.asarray(model.initial(p)).ravel()[:, None] * (1.0 + 0.1 * rng.random((model.outputs.size1_in(0), count)))
    expected = [np.asarray(o) for o in model.outputs.map(count)(s, p)]
    got = call_columns(model.outputs, s, p)
    assert len(got) == len(expected)
    for e, g in zip(expected, got):
        assert g.shape == e.shape == (1, count)
        assert np.array_equal(e, g)


def test_maps_are_built_once_per_chunk_size():
    x, k = ca.SX.sym("x"), ca.SX.sym("k")
    f = ca.Function("f", [x, k], [k * x ** 2, x + 1])
    backend._mapped.cache_clear()
    for count in range(1, 300, 7):
        sq, plus = call_columns(f, np.arange(count, dtype=float)[None, :], np.array([2.0]))
        assert np.array_equal(sq.ravel(), 2.0 * np.arange(count) ** 2)
        assert np.array_equal(plus.ravel(), np.arange(count) + 1.0)
    assert backend._mapped.cache_info().currsize <= len(COLUMN_CHUNKS)
