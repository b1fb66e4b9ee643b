"""The path error (distance to the whole curve) against an independent search."""

from __future__ import annotations

import numpy as np
import pytest

from timescale import load_path
from timescale.simulation.metrics import path_error


def _brute_force(path, q: np.ndarray, samples: int = 100_001) -> np.ndarray:
    """Nearest of ``samples`` curve points, then golden-section search on ``|q - f(s)|``
    over the two sample cells around it (no derivatives, no coarse grid of ours)."""
    s = np.linspace(path.s0, path.sf, samples)
    curve = path(s)[0]
    out = np.empty(len(q))
    phi = (np.sqrt(5) - 1) / 2
    for i, qi in enumerate(q):
        j = int(np.argmin(((curve - qi) ** 2).sum(axis=1)))
        a, b = s[max(j - 1, 0)], s[min(j + 1, samples - 1)]

        def dist(x, qi=qi):
            return float(np.linalg.norm(path(x)[0] - qi))

        c, d = b - phi * (b - a), a + phi * (b - a)
        fc, fd = dist(c), dist(d)
        for _ in range(80):
            if fc < fd:
                b, d, fd = d, c, fc
                c = b - phi * (b - a)
                fc = dist(c)
            else:
                a, c, fc = c, d, fd
                d = a + phi * (b - a)
                fd = dist(d)
        out[i] = min(fc, fd, np.linalg.norm(curve[j] - qi))
    return out


@pytest.mark.parametrize("name", ["paper-ellipse", "ur5-demo"])
def test_path_error_matches_brute_force(name):
    path = load_path(name)
    rng = np.random.default_rng(3)
    s = rng.uniform(path.s0, path.sf, 60)
    on = path(s)[0]
    scale = np.abs(on).max()
    # near the curve (a tracking error), moderately off, and far (another branch may win)
    ends = path(np.concatenate([path.s0 + (path.sf - path.s0) * rng.uniform(0, 0.01, 10),
                                path.sf - (path.sf - path.s0) * rng.uniform(0, 0.01, 10)]))[0]
    q = np.vstack([ends + rng.normal(0, 1e-6 * scale, ends.shape),  # where f' -> 0 (splines)
                   on + rng.normal(0, 1e-4 * scale, on.shape),
                   on + rng.normal(0, 3e-2 * scale, on.shape),
                   rng.uniform(-scale, scale, (30, path.dim)),
                   path(np.array([path.s0, path.sf]))[0]])  # on the curve: distance 0
    ref = _brute_force(path, q)
    # a hint near the foot point (a reference's s), and a misleading one (random)
    hints = {"none": None,
             "near": np.concatenate([rng.uniform(path.s0, path.sf, 20), s, s,
                                     rng.uniform(path.s0, path.sf, 32)]),
             "random": rng.uniform(path.s0, path.sf, len(q))}
    for name_, hint in hints.items():
        ours = path_error(path, q, hint)
        # the same distance to 1e-9 of the path's size: both searches have converged
        assert np.abs(ours - ref).max() <= 1e-9 * scale, (name_, np.abs(ours - ref).max())
        assert ours[-2:].max() <= 1e-12
