"""Defects found by fuzzing the closed loop (issue: robustness campaign), each at its root."""

from __future__ import annotations

import numpy as np
import pytest

from wbc_dmp.dmp import Dmp, DmpConfig
from wbc_dmp.dmp.primitive import MAX_KERNELS
from wbc_dmp.sim.demos import reach_demo


@pytest.mark.parametrize(("n_kernels", "alpha"), [(110, 4.0), (300, 4.0), (100, 2.0), (MAX_KERNELS, 4.0)])
def test_exponential_output_stays_finite_after_convergence(n_kernels, alpha):
    # the raw kernel sum becomes subnormal far from every centre; the output used to turn NaN for ever
    t, Y = reach_demo()
    dmp = Dmp.fit(t, Y, system="exponential", n_kernels=n_kernels, alpha=alpha)
    r = dmp.rollout(dt=0.002, deadline=4.0, t_end=30.0)
    assert np.isfinite(r.x).all() and np.isfinite(r.xdd).all()
    np.testing.assert_allclose(r.x[-1], Y[-1], atol=1e-3)


def test_kernel_count_has_an_upper_bound_named_in_the_error():
    with pytest.raises(ValueError, match=rf"n_kernels must be <= {MAX_KERNELS}.*1000000"):
        DmpConfig(n_kernels=10**6)
