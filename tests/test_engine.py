"""The general engine: find_barrier on toy systems with known answers."""

import numpy as np
import pytest

from uavcert.engine import BarrierStatus, find_barrier
from uavcert.polynomial import Polynomial


def test_find_barrier_prajna_example():
    """Prajna & Jadbabaie (HSCC 2004), Example 1: a known safe system, strings parsed safely."""
    res = find_barrier(
        ["x2", "-x1 + x1^3/3 - x2"],
        ["x1", "x2"],
        initial=["0.25 - (x1 - 1.5)^2 - x2^2"],
        unsafe=["0.16 - (x1 + 1)^2 - (x2 + 1)^2"],
        domain=["9 - x1^2", "9 - x2^2"],
        degree=4,
        derivative_rate=0.1,
        sample_bounds=[(-3, 3), (-3, 3)],
        solver="csdp",
    )
    assert res.status is BarrierStatus.VERIFIED, res.checks.reasons
    # Independent of the checker: signs on the two discs, by brute force.
    t = np.linspace(0, 2 * np.pi, 200)
    r = np.sqrt(np.random.default_rng(0).uniform(0, 1, 200))
    x0 = np.column_stack([1.5 + 0.5 * r * np.cos(t), 0.5 * r * np.sin(t)])
    xu = np.column_stack([-1 + 0.4 * r * np.cos(t), -1 + 0.4 * r * np.sin(t)])
    assert np.all(res.evaluate(x0) <= 0) and np.all(res.evaluate(xu) > 0)


def test_find_barrier_reachable_unsafe_set_is_not_verified():
    res = find_barrier(
        ["1", "0"], ["x", "y"],
        initial=["0.01 - x^2 - y^2"], unsafe=["0.01 - (x - 1)^2 - y^2"],
        domain=["4 - x^2", "4 - y^2"], degree=4, solver="csdp", sample_bounds=[(-2, 2), (-2, 2)],
    )
    assert res.status is not BarrierStatus.VERIFIED
    assert not res.verified


def test_find_barrier_rejects_unknown_option():
    with pytest.raises(TypeError):
        find_barrier(["1"], ["x"], ["1 - x^2"], ["x - 2"], frobnicate=1)
    assert isinstance(Polynomial.constant(1.0, 1), Polynomial)
