"""MPJPE and PA-MPJPE (humocap.metrics) against scipy's Procrustes and known similarities."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import orthogonal_procrustes
from scipy.spatial import procrustes
from scipy.spatial.transform import Rotation

from humocap.errors import HumocapError
from humocap.metrics import mpjpe, pa_mpjpe, procrustes_align


def test_an_exact_similarity_is_undone():
    rng = np.random.default_rng(1)
    y = rng.normal(size=(16, 3))
    rot = Rotation.from_rotvec([0.3, -1.2, 0.5]).as_matrix()
    x = 0.7 * y @ rot.T + [1.0, 2.0, 3.0]
    np.testing.assert_allclose(procrustes_align(x, y), y, atol=1e-12)
    assert pa_mpjpe(x, y) < 1e-12 and mpjpe(x, y) > 1.0


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_the_alignment_agrees_with_scipy(seed):
    """scipy.spatial.procrustes standardises both sets; its disparity is the summed squared
    distance there.  Our aligned x, in y's units, gives the same when standardised, and its
    rotation is scipy's orthogonal_procrustes of the centred sets (without a reflection)."""
    rng = np.random.default_rng(seed)
    y = rng.normal(size=(12, 3))
    x = rng.uniform(0.3, 3.0) * y @ Rotation.random(random_state=rng).as_matrix().T + rng.normal(0, 0.2, (12, 3))
    _, _, disparity = procrustes(y, x)
    b = y - y.mean(0)
    aligned = procrustes_align(x, y) - y.mean(0)
    assert np.sum((aligned - b) ** 2) / np.sum(b * b) == pytest.approx(disparity, rel=1e-7, abs=1e-12)
    r, _ = orthogonal_procrustes(x - x.mean(0), b)
    if np.linalg.det(r) > 0:                          # scipy's may be a reflection; ours never is
        scaled = (x - x.mean(0)) @ r
        np.testing.assert_allclose(aligned / np.linalg.norm(aligned), scaled / np.linalg.norm(scaled), atol=1e-9)


def test_no_reflection_is_taken():
    rng = np.random.default_rng(2)
    y = rng.normal(size=(10, 3))
    mirrored = y * [-1.0, 1.0, 1.0]
    assert pa_mpjpe(mirrored, y) > 0.1                # a mirror image is not the same pose


def test_rows_with_nan_are_left_out_and_bad_shapes_are_named():
    y = np.random.default_rng(3).normal(size=(8, 3))
    x = y.copy()
    x[2] = np.nan
    assert pa_mpjpe(x, y) < 1e-12 and mpjpe(x, y) == 0.0
    with pytest.raises(HumocapError, match=r"same shape \(N, 3\)"):
        pa_mpjpe(y[:, :2], y[:, :2])
    with pytest.raises(HumocapError, match="at least 3"):
        mpjpe(np.full((4, 3), np.nan), y[:4])
