"""The compiled covariance kernels (companion/estimators/kalman_kernels.py) against the numpy
arithmetic they stand in for (ekf_attitude.py): the same equations, so the same numbers to
rounding (BLAS sums in its own order), on random filters of both EKFs' sizes, with blocks
gated in and out, an angle residual to wrap, and the attitude EKF flown both ways."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter

from companion.estimators import AttitudeEkf, AttitudeEkfConfig, ekf_attitude
from companion.estimators.kalman_jit import kernels
from estim_synth import Noise, bench_profile, fly

K = kernels()
pytestmark = pytest.mark.skipif(K is None, reason="numba missing or MAVHIL_JIT=0")
TOL = 1e-12


def spd(rng, n):
    A = rng.standard_normal((n, n))
    return A @ A.T / n + 0.1 * np.eye(n)


def random_filter(rng, n):
    ekf = ExtendedKalmanFilter(dim_x=n, dim_z=3)
    ekf.x = rng.standard_normal((n, 1))
    ekf.P = spd(rng, n)
    return ekf


def random_blocks(rng, n, sizes, far=()):
    """Blocks (z, H, h, R, gate, angle); those in ``far`` have residuals far past the gate,
    the other 1-row ones are angles with residuals beyond ±π to wrap."""
    blocks = []
    for b, m in enumerate(sizes):
        H = rng.standard_normal((m, n))
        h = rng.standard_normal(m)
        z = h + rng.standard_normal(m) * (100.0 if b in far else 0.3)
        angle = m == 1 and b not in far
        if angle:
            z = z + 2.0 * np.pi  # the same angle, one turn off
        blocks.append((z, H, h, spd(rng, m), 16.0, angle))
    return blocks


@pytest.mark.parametrize("n", [7, 20])
@pytest.mark.parametrize("sizes,far", [((3,), ()), ((3, 1), ()), ((3, 1), (0,)), ((2, 3, 1), (1,)),
                                       ((6,), ()), ((3, 1), (0, 1)), ((5,), (0,))])
def test_the_compiled_gated_update_is_numpys(n, sizes, far):
    rng = np.random.default_rng(100 * n + len(sizes) + 10 * len(far))
    ekf = random_filter(rng, n)
    blocks = random_blocks(rng, n, sizes, far)
    plain, compiled = copy.deepcopy(ekf), copy.deepcopy(ekf)
    ok_p, worst_p, rej_p = ekf_attitude.gated_fuse(plain, blocks)
    ok_c, worst_c, rej_c = ekf_attitude.gated_fuse(compiled, blocks, K)
    assert ok_c == ok_p and rej_c == rej_p == len(far)
    assert worst_c == pytest.approx(worst_p, rel=TOL)
    assert np.allclose(compiled.x, plain.x, rtol=0, atol=TOL)
    assert np.allclose(compiled.P, plain.P, rtol=0, atol=TOL)
    if rej_p == len(blocks):  # nothing fused: the state untouched
        assert np.array_equal(compiled.x, ekf.x) and np.array_equal(compiled.P, ekf.P)


def test_the_attitude_filter_flies_the_same_either_way():
    """A 6 s flight of manoeuvres with GPS through both arithmetics: every frame's attitude,
    bias and covariance agree to rounding (1e-9 after 300 frames of it compounding)."""
    frames, truth = fly(6.0, bench_profile, Noise(), seed=4)
    compiled = AttitudeEkf(AttitudeEkfConfig(q0=truth[0].q_wb))
    plain = AttitudeEkf(AttitudeEkfConfig(q0=truth[0].q_wb))
    plain._kernels = None
    assert compiled._kernels is not None
    for frame in frames:
        a, b = compiled.update(frame, 0.02), plain.update(frame, 0.02)
        assert np.allclose(a.q_wb, b.q_wb, rtol=0, atol=1e-9)
        assert np.allclose(a.gyro_bias_b, b.gyro_bias_b, rtol=0, atol=1e-9)
        assert np.allclose(compiled._ekf.P, plain._ekf.P, rtol=0, atol=1e-9)
    assert compiled.realignments == plain.realignments


@pytest.mark.parametrize("kinds", [("dir",), ("yaw",), ("dir", "yaw")])
@pytest.mark.parametrize("far", [(), (0,), (0, 1)])
def test_the_attitude_blocks_built_compiled_are_numpys_blocks(kinds, far):
    """kalman_kernels.attitude_fuse builds the direction and heading blocks itself: the same
    verdicts, ratio, x and P, to the bit, as the numpy blocks (_block) through fuse."""
    far = tuple(i for i in far if i < len(kinds))
    rng = np.random.default_rng(7 * len(kinds) + len(far))
    rejected = 0
    for _ in range(20):
        ekf = AttitudeEkf(AttitudeEkfConfig())
        q = rng.standard_normal(4)
        q /= np.linalg.norm(q)
        ekf._store(q.tolist(), *(rng.standard_normal(3) * 0.01).tolist())
        ekf._ekf.P = spd(rng, 7) * 1e-2
        blocks = []
        x = ekf._xl
        for i, kind in enumerate(kinds):
            off = 1.0 if i in far else 0.01  # far past the gate, or well inside it
            if kind == "dir":
                u = rng.standard_normal(3)
                u = tuple((u / np.linalg.norm(u)).tolist())
                z = ekf_attitude.h_dir(x, u) + rng.standard_normal(3) * off
                blocks.append(("dir", tuple((z / np.linalg.norm(z)).tolist()), u, 1e-3,
                               ekf._gate3))
            else:  # a turn off the predicted heading, past ±π at times (wrapped)
                psi = float(ekf_attitude.h_yaw(x)[0] + rng.normal(0.0, off) + 2 * np.pi)
                blocks.append(("yaw", psi, 1e-3, ekf._gate1))
        numpy_blocks = [ekf._block(b) for b in blocks]
        other = copy.deepcopy(ekf)
        got = ekf._fuse_kernel(blocks, K["attitude_fuse"])
        want = ekf_attitude.gated_fuse(other._ekf, numpy_blocks, K)
        assert got == want
        assert np.array_equal(ekf._ekf.x, other._ekf.x) and np.array_equal(ekf._ekf.P, other._ekf.P)
        rejected += got[2]
    assert (rejected > 0) == bool(far)  # the gate's both ways were taken
