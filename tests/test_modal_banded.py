"""The banded path of free-vibration analysis (long chains, issue 13 item 5): it agrees with
the dense path on a non-proportionally damped chain, it is the path taken there, and blocks
it cannot vouch for (a rigid-body mode, heavy damping) fall back to the dense path."""

from __future__ import annotations

import numpy as np
import pytest

from ptmc.runtime import modal, modal_banded

N = modal_banded.BANDED_FROM + 20


def chain(n: int, c: float = 1.0, grounded: bool = True):
    """bench/chain_benchmark.py's chain: J = 0.01, k = 1e4, c between neighbours; the last
    node grounded by k (a spring only)."""
    J, k = 0.01, 1e4
    M = np.eye(n) * J
    K = np.zeros((n, n))
    C = np.zeros((n, n))
    for i in range(n - 1):
        for A, v in ((K, k), (C, c)):
            A[i, i] += v
            A[i + 1, i + 1] += v
            A[i, i + 1] -= v
            A[i + 1, i] -= v
    if grounded:
        K[-1, -1] += k
    return M, C, K, [f"n{i}" for i in range(n)]


def analyse(M, C, K, names, banded: bool, monkeypatch):
    with monkeypatch.context() as patch:
        if not banded:
            patch.setattr(modal_banded, "BANDED_FROM", 10**9)
        return modal.modal_analysis(M, C, K, names)


def figures(modes):
    return (np.array([m.frequency_hz for m in modes]),
            np.array([m.damping_ratio if m.damping_ratio is not None else np.nan
                      for m in modes]),
            np.array([m.damped_frequency_hz if m.damped_frequency_hz is not None else np.nan
                      for m in modes]))


def test_the_banded_path_agrees_with_the_dense_one_and_is_taken(monkeypatch):
    M, C, K, names = chain(N)
    calls = []
    original = modal_banded.banded_modes

    def spy(*args):
        result = original(*args)
        calls.append(result is not None)
        return result

    with monkeypatch.context() as patch:
        patch.setattr(modal, "banded_modes", spy)
        fast = modal.modal_analysis(M, C, K, names)
    assert calls == [True]
    dense = analyse(M, C, K, names, False, monkeypatch)
    for a, b in zip(figures(fast), figures(dense), strict=True):
        assert np.allclose(a, b, rtol=1e-9, atol=0)
    # the damping is not proportional: the ratios are not those of a scalar formula
    zeta = figures(fast)[1]
    assert zeta.max() / zeta.min() > 100
    for i in (0, N // 2, N - 1):
        assert np.allclose([fast[i].shape[q] for q in names],
                           [dense[i].shape[q] for q in names], atol=1e-9)


def test_a_rigid_body_mode_takes_the_dense_path(monkeypatch):
    M, C, K, names = chain(N, grounded=False)
    assert modal_banded.banded_modes(M, C, K, modal.GROWTH_TOLERANCE) is None
    modes = modal.modal_analysis(M, C, K, names)
    assert modes[0].rigid and not modes[1].rigid


def test_heavy_damping_falls_back_to_the_dense_path(monkeypatch):
    M, C, K, names = chain(N, c=50.0)  # ζ ≈ (c/k)·ω/2: the highest modes are overdamped
    assert modal_banded.banded_modes(M, C, K, modal.GROWTH_TOLERANCE) is None
    modes = modal.modal_analysis(M, C, K, names)
    assert max(m.damping_ratio for m in modes) > 1 and modes[0].damping_ratio < 1


def test_shapes_are_mappings_equal_to_dicts():
    M, C, K, names = chain(3)
    mode = modal.modal_analysis(M, C, K, names)[0]
    assert mode.shape == dict(mode.shape) and list(mode.shape) == names
    assert mode.as_dict()["shape"] == dict(mode.shape)
    with pytest.raises(KeyError):
        mode.shape["nowhere"]
