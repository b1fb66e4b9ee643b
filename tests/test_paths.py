"""Paths: exact derivatives against finite differences; splines through their waypoints."""

from __future__ import annotations

import numpy as np
import pytest

from timescale import load_path, spline_path


def _central_differences(path, s, h):
    f = lambda x: path(x)[0]  # noqa: E731
    d1 = (f(s + h) - f(s - h)) / (2 * h)
    d2 = (f(s + h) - 2 * f(s) + f(s - h)) / h**2
    return d1, d2


@pytest.mark.parametrize("name", ["paper-ellipse", "ur5-demo", "panda-demo"])
def test_derivatives_match_finite_differences(name):
    path = load_path(name)
    h = 1e-4 * (path.sf - path.s0)
    s = np.linspace(path.s0 + 2 * h, path.sf - 2 * h, 97)
    s = s[np.all(np.abs(s[:, None] - path.breakpoints[None, :]) > 3 * h, axis=1)]
    _, fd, fdd = path(s)
    d1, d2 = _central_differences(path, s, h)
    # truncation error O(h^2 f''') for d1, O(h^2 f'''') + round-off eps/h^2 for d2
    scale = max(1.0, np.abs(fdd).max())
    assert np.abs(fd - d1).max() <= 1e-6 * scale
    assert np.abs(fdd - d2).max() <= 1e-4 * scale


def test_ellipse_closed_form():
    s = np.linspace(0, 2 * np.pi, 11)
    q, dq, ddq = load_path("paper-ellipse")(s)
    np.testing.assert_allclose(q, np.c_[0.4 * (1 - np.cos(s)), 0.8 * np.sin(s)], atol=1e-15)
    np.testing.assert_allclose(dq, np.c_[0.4 * np.sin(s), 0.8 * np.cos(s)], atol=1e-15)
    np.testing.assert_allclose(ddq, np.c_[0.4 * np.cos(s), -0.8 * np.sin(s)], atol=1e-15)


@pytest.mark.parametrize("parameterization", ["chord", "uniform"])
@pytest.mark.parametrize("end_condition", ["clamped", "natural"])
def test_spline_interpolates_and_is_c2(rng, parameterization, end_condition):
    wp = np.cumsum(rng.uniform(-1, 1, (6, 3)), axis=0)
    path = spline_path(wp, parameterization=parameterization, end_condition=end_condition)
    knots = np.concatenate([[0.0], path.breakpoints, [1.0]])
    np.testing.assert_allclose(path(knots)[0], wp, atol=1e-12)
    eps = 1e-9
    left, right = path(path.breakpoints - eps), path(path.breakpoints + eps)
    for k in range(3):  # value, first and second derivative continuous at the knots
        np.testing.assert_allclose(left[k], right[k], atol=1e-6 * (1 + np.abs(left[k]).max()))
    ends = path(np.array([0.0, 1.0]))
    if end_condition == "clamped":
        np.testing.assert_allclose(ends[1], 0.0, atol=1e-12)
    else:
        np.testing.assert_allclose(ends[2], 0.0, atol=1e-9)


def test_clamped_end_derivatives_given():
    wp = np.array([[0.0, 0.0], [1.0, 2.0], [2.0, 1.0]])
    path = spline_path(wp, start_derivative=[1.0, -1.0], end_derivative=[0.5, 0.5])
    np.testing.assert_allclose(path(np.array([0.0, 1.0]))[1], [[1.0, -1.0], [0.5, 0.5]],
                               atol=1e-12)


def test_csv_with_header(tmp_path):
    file = tmp_path / "wp.csv"
    file.write_text("a,b\n0,0\n1,2\n# comment\n\n2,1\n")
    path = load_path(str(file))
    np.testing.assert_allclose(path.waypoints, [[0, 0], [1, 2], [2, 1]])
