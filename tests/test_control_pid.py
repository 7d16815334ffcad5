"""Cartesian PID law (wbc_dmp.control.pid)."""

from __future__ import annotations

import numpy as np
import pytest

from wbc_dmp.control import CartesianPid, PidConfig


def test_law_matches_the_equation():
    cfg = PidConfig(kp=(100.0, 200.0, 300.0), kd=(10.0, 20.0, 30.0), ki=(5.0, 6.0, 7.0), integral_limit=(1.0, 1.0, 1.0))
    pid = CartesianPid(cfg)
    rng = np.random.default_rng(0)
    I = np.zeros(3)
    dt = 0.002
    for _ in range(50):
        x, xd, xr, xdr, xddr = (rng.normal(size=3) * 0.1 for _ in range(5))
        a = pid.update(x, xd, xr, xdr, xddr, dt)
        I = I + dt * (xr - x)
        expect = xddr + np.array(cfg.kd) * (xdr - xd) + np.array(cfg.kp) * (xr - x) + np.array(cfg.ki) * I
        np.testing.assert_allclose(a, expect, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(pid.integral, I, rtol=1e-12, atol=1e-15)


def test_anti_windup_clamp_and_recovery():
    cfg = PidConfig(kp=(0.0,) * 3, kd=(0.0,) * 3, ki=(100.0,) * 3, integral_limit=(0.01, 0.02, 0.03))
    pid = CartesianPid(cfg)
    z = np.zeros(3)
    for _ in range(10000):  # 20 s of a 1 m error
        a = pid.update(z, z, np.array([1.0, -1.0, 1.0]), z, z, 0.002)
    np.testing.assert_allclose(pid.integral, [0.01, -0.02, 0.03])
    np.testing.assert_allclose(a, [1.0, -2.0, 3.0])
    # the error changes sign: the clamped integral unwinds immediately (no stored windup)
    pid.update(z, z, np.array([-1.0, 1.0, -1.0]), z, z, 0.002)
    assert np.all(np.abs(pid.integral) < np.array([0.01, 0.02, 0.03]))


def test_dt_change_keeps_the_integral():
    pid = CartesianPid(PidConfig())
    z = np.zeros(3)
    e = np.array([0.001, 0.002, -0.001])
    pid.update(z, z, e, z, z, 0.002)
    I1 = pid.integral
    pid.update(z, z, e, z, z, 0.01)
    np.testing.assert_allclose(pid.integral, I1 + 0.01 * e, rtol=1e-12)


@pytest.mark.filterwarnings("error")
def test_nonfinite_reference_leaves_the_integral_untouched():
    pid = CartesianPid(PidConfig())
    z = np.zeros(3)
    pid.update(z, z, np.full(3, 0.001), z, z, 0.002)
    I = pid.integral
    for bad in (np.array([np.nan, 0, 0]), np.array([np.inf, 0, 0])):
        a = pid.update(z, z, bad, z, z, 0.002)
        assert not np.all(np.isfinite(a))
        np.testing.assert_array_equal(pid.integral, I)
        a = pid.update(z, z, z, bad, z, 0.002)
        assert not np.all(np.isfinite(a))
        np.testing.assert_array_equal(pid.integral, I)
    # a bad acceleration reference alone, with a valid position error: NaN out, integral untouched
    a = pid.update(z, z, np.full(3, 0.001), z, np.array([0.0, np.inf, 0.0]), 0.002)
    assert np.all(np.isnan(a))
    np.testing.assert_array_equal(pid.integral, I)


def test_bad_gains_raise():
    with pytest.raises(ValueError, match="PidConfig.kp"):
        PidConfig(kp=(1.0, -1.0, 1.0))
    with pytest.raises(ValueError, match="PidConfig.ki"):
        PidConfig(ki=(1.0, 1.0))
    with pytest.raises(ValueError, match="PidConfig.integral_limit"):
        PidConfig(integral_limit=(0.1, float("nan"), 0.1))
    with pytest.raises(ValueError, match="config"):
        CartesianPid({"kp": 1.0})
    with pytest.raises(ValueError, match="dt"):
        CartesianPid().update(np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), np.zeros(3), 0.0)


def test_stacked_update_equals_update():
    rng = np.random.default_rng(3)
    p1, p2 = CartesianPid(PidConfig()), CartesianPid(PidConfig())
    for _ in range(20):
        x, xd, xr, xdr, xddr = rng.normal(size=(5, 3))
        a1 = p1.update(x, xd, xr, xdr, xddr, 0.002)
        p2.measured[:3] = x
        p2.measured[3:6] = xd
        a2 = p2.update_stacked(np.concatenate([xr, xdr, xddr]), 0.002, np.empty(3))
        np.testing.assert_array_equal(a1, a2)
