"""Generated C: same numbers as CasADi's VM, cache reused across processes, VM fallback."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import casadi as ca
import numpy as np
import pytest

from timescale.codegen import compile as tc
from timescale.codegen.batch import BatchFunction


def _test_function(tag: str) -> ca.Function:
    x = ca.SX.sym("x", 3)
    y = ca.SX.sym("y")
    return ca.Function(f"f_{tag}", [x, y], [ca.sin(x) * y + x[0] ** 3, ca.densify(ca.diag(x))],
                       ["x", "y"], ["a", "M"])


def test_compiled_matches_vm(tmp_path, rng):
    fn = _test_function("vm")
    compiled = tc.compile_function(fn, directory=tmp_path)
    x = rng.normal(size=(100, 3))
    y = rng.normal(size=(100, 1))
    fast = BatchFunction(compiled)
    assert fast.native is not None
    a1, M1 = fast(x, y)
    a2, M2 = BatchFunction(fn)(x, y)
    assert a1.shape == (100, 3) and M1.shape == (100, 3, 3)
    assert np.abs(a1 - a2).max() <= 1e-12 and np.abs(M1 - M2).max() <= 1e-12
    np.testing.assert_allclose(M1[5], np.diag(x[5]), atol=0)
    single = fast(x[0], y[0])
    np.testing.assert_allclose(single[0], a2[0], atol=1e-12)


SCRIPT = textwrap.dedent("""
    import casadi as ca, json, sys
    from timescale.codegen import compile as tc
    x = ca.SX.sym("x", 3); y = ca.SX.sym("y")
    fn = ca.Function("f_cache", [x, y], [ca.sin(x) * y + x[0] ** 3], ["x", "y"], ["a"])
    out = tc.compile_function(fn, directory=sys.argv[1])
    print(json.dumps({**tc.stats, "value": float(out([1, 2, 3], 2)[0])}))
""")


def _run(directory):
    import json

    res = subprocess.run([sys.executable, "-c", SCRIPT, str(directory)], capture_output=True,
                         text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def test_cache_reused_by_a_second_process(tmp_path):
    first = _run(tmp_path)
    second = _run(tmp_path)
    assert first["compiled"] == 1 and first["loaded_from_cache"] == 0
    assert second["compiled"] == 0 and second["loaded_from_cache"] == 1
    assert first["value"] == second["value"] == pytest.approx(np.sin(1) * 2 + 1)
    assert len(list(tmp_path.glob("*.so"))) == 1


def test_concurrent_compilation_is_safe(tmp_path):
    procs = [subprocess.Popen([sys.executable, "-c", SCRIPT, str(tmp_path)],
                              stdout=subprocess.PIPE, text=True) for _ in range(3)]
    outs = [p.communicate()[0] for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    assert len(list(tmp_path.glob("*.so"))) == 1
    assert not list(tmp_path.glob(".*.tmp"))
    assert not list(tmp_path.glob("*.lock"))  # the lock goes with the build


def test_no_compiler_falls_back_with_one_warning(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "no-such-compiler-xyz")
    monkeypatch.setattr(tc, "_warned_no_compiler", False)
    fn = _test_function("nocc")
    with pytest.warns(RuntimeWarning, match="no C compiler found"):
        out = tc.compile_function(fn, directory=tmp_path)
    assert out is fn
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        tc.compile_function(_test_function("nocc2"), directory=tmp_path)  # no second warning
    assert not list(tmp_path.glob("*.so"))


def test_broken_compiler_is_a_clear_error(tmp_path, monkeypatch):
    monkeypatch.setenv("CC", "false")
    with pytest.raises(tc.CompilationError, match="f_broken.*failed"):
        tc.compile_function(_test_function("broken"), directory=tmp_path)
    assert os.listdir(tmp_path) == []  # no library, no lock file, no partial build


def test_c_identifier_is_a_valid_casadi_name():
    for name in ("robust_nominal_-0.10", "lab2*inertia", "9lives", "a--b__c_", "x"):
        ident = tc.c_identifier(name)
        x = ca.SX.sym("x")
        ca.Function(f"loop_{ident}", [x], [x * 2])  # must not raise
        assert "__" not in ident and ident[0].isalpha()


def test_source_patches_apply_to_this_casadi(tmp_path, monkeypatch):
    """Each of patches.SOURCE_PATCHES finds its text in this CasADi's generated C (a new
    CasADi that writes its helpers otherwise would silently lose them: slower, not wrong),
    and the patched library gives the unpatched one's numbers, NaN and ties included."""
    x = ca.SX.sym("x")
    grid, values = ca.SX.sym("g", 5), ca.SX.sym("c", 5)
    look = ca.interpolant("look", "linear", [5], 1, {"lookup_mode": ["binary"]})
    fn = ca.Function("patched", [x, grid, values],
                     [ca.vertcat(look(x, grid, values), ca.fmin(x, 1.0), ca.fmax(x, 1.0),
                                 ca.fmin(1.0, x), ca.fmax(1.0, x), x**2)])
    gen = ca.CodeGenerator("patched.c", {"with_header": False})
    gen.add(fn)
    gen.generate(str(tmp_path) + os.sep)
    text = (tmp_path / "patched.c").read_text()
    from timescale.codegen import patches

    assert [old in text for old, _ in patches.SOURCE_PATCHES] == [True] * len(
        patches.SOURCE_PATCHES)
    patched = tc.compile_functions([fn], "patched", directory=tmp_path / "a")[0]
    monkeypatch.setattr(patches, "SOURCE_PATCHES", ())
    plain = tc.compile_functions([fn], "patched", directory=tmp_path / "b")[0]
    g, c = np.array([0.0, 1.0, 2.0, 4.0, 8.0]), np.array([3.0, -1.0, 2.0, 5.0, 7.0])
    for xv in (-1.0, 0.0, 0.5, 1.0, 2.0, 3.0, 7.99, 8.0, 9.0, np.nan, -0.0, np.inf, -np.inf):
        ours, theirs = (np.array(f(xv, g, c)).ravel() for f in (patched, plain))
        assert np.array_equal(ours, theirs, equal_nan=True), (xv, ours, theirs)
        assert np.array_equal(np.signbit(ours), np.signbit(theirs)), (xv, ours, theirs)


def test_cache_folders_are_private(tmp_path, monkeypatch):
    """A new cache folder is created 0700; a folder others can write to (where anyone
    could plant the library timescale loads) is not used: one warning, and the library is
    built in a private folder of the user's instead."""
    fresh = tmp_path / "new" / "cache"
    tc.compile_function(_test_function("fresh"), directory=fresh)
    assert fresh.stat().st_mode & 0o777 == 0o700 and list(fresh.glob("*.so"))
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    with pytest.warns(RuntimeWarning, match="is writable by others: a library planted"):
        fn = tc.compile_function(_test_function("shared"), directory=shared)
    assert list(shared.iterdir()) == []
    private = tmp_path / "home" / ".cache" / f"timescale-private-{os.getuid()}"
    assert private.stat().st_mode & 0o777 == 0o700 and list(private.glob("*.so"))
    x, y = np.array([0.1, 0.2, 0.3]), 2.0
    np.testing.assert_allclose(np.array(fn(x, y)[0]), np.array(_test_function("shared")(x, y)[0]),
                               rtol=1e-14)


def test_plan_and_simulate_without_a_c_compiler(tmp_path):
    """With no C compiler (CC names none), plan and simulate still run end to end, on
    CasADi's virtual machine, with one warning, nothing in the cache, and the numbers of
    the compiled code (to round-off: the VM and the C code round differently)."""
    import json

    from timescale.simulation.run import simulate
    from timescale.simulation.scenario import load_scenario

    env = dict(os.environ, CC=str(tmp_path / "no-such-cc"),
               TIMESCALE_CACHE_DIR=str(tmp_path / "cache"))
    res = subprocess.run([sys.executable, "-m", "timescale", "simulate", "paper-fig5",
                          "--json", "-"], capture_output=True, text=True, env=env,
                         cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert res.stderr.count("no C compiler found") == 1
    assert not list((tmp_path / "cache").glob("**/*.so"))
    vm = json.loads(res.stdout)
    compiled = simulate(load_scenario("paper-fig5")).summary()
    assert vm["reached_end"] and compiled["reached_end"]
    for key in ("plan_traversal_time", "traversal_time", "max_path_error", "min_gamma"):
        assert vm[key] == pytest.approx(compiled[key], rel=1e-6), key


def test_a_library_others_can_write_is_not_loaded(tmp_path):
    """A library file in the (private) cache that others can write to - or that another
    user owns - could have been replaced: it is not loaded but built again, with a
    warning."""
    fn = _test_function("planted")
    tc.compile_function(fn, directory=tmp_path)
    (lib,) = tmp_path.glob("*.so")
    lib.chmod(0o666)
    with pytest.warns(RuntimeWarning, match="writable by others: it is not loaded"):
        again = tc.compile_function(fn, directory=tmp_path)
    assert lib.stat().st_mode & 0o022 == 0
    x = np.array([0.1, 0.2, 0.3])
    np.testing.assert_allclose(np.array(again(x, 2.0)[0]), np.array(fn(x, 2.0)[0]), rtol=1e-14)


def test_one_evaluator_native_or_virtual_machine(tmp_path, rng):
    """native.Evaluator evaluates a batch and a recurrence the same way whether its
    function was compiled here (the library's C loop) or not (CasADi's VM): the same
    shapes and the same numbers (1e-12), and never None."""
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 2)
    fn = ca.Function("rec", [x, u], [ca.vertcat(x[0] + 0.1 * ca.sin(x[1]), 0.9 * x[1] + u[0]),
                                     x[0] * u[1]], ["x", "u"], ["x_next", "y"])
    from timescale.codegen.native import Evaluator

    native, vm = Evaluator(tc.compile_function(fn, directory=tmp_path)), Evaluator(fn)
    assert native.native is not None and vm.native is None
    states, inputs = rng.normal(size=(50, 2)), rng.normal(size=(50, 2))
    for a, b in zip(native.batch([states, inputs], 50), vm.batch([states, inputs], 50)):
        assert a.shape == b.shape and np.abs(a - b).max() <= 1e-12
    same = native.batch([states, np.array([0.5, -1.0])], 50)[1]    # an input held fixed
    np.testing.assert_allclose(same[:, 0], states[:, 0] * -1.0, rtol=1e-15)
    for a, b in zip(native.scan(states[0], [inputs], 50, with_initial=True),
                    vm.scan(states[0], [inputs], 50, with_initial=True)):
        assert a.shape == b.shape and np.abs(a - b).max() <= 1e-12
    assert native.scan(states[0], [inputs], 50, with_initial=True)[0].shape == (51, 2)
