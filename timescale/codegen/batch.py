"""Calling CasADi functions on numbers, one point or a whole batch at a time.

:class:`BatchFunction` wraps a ``casadi.Function`` whose inputs and outputs are
column vectors or matrices.  Called with CasADi symbols it returns symbols;
called with numpy arrays it returns numpy arrays:

* inputs of shape ``(k,)`` give outputs of shape ``(r,)`` (or ``(r, c)``);
* inputs of shape ``(N, k)`` are evaluated in one call of ``Function.map(N)``
  and give outputs of shape ``(N, r)`` (or ``(N, r, c)``).

This keeps Python out of per-point loops: a grid of N points costs one call.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ..errors import TimescaleError
from .native import native_batch

_SYMBOLIC = (ca.SX, ca.MX)


def dense_function(name: str, inputs: list, outputs: list, names_in: list[str],
                   names_out: list[str]) -> ca.Function:
    """``casadi.Function`` with dense outputs (structural zeros stored), so that every
    point of a batch has the same layout in memory."""
    return ca.Function(name, inputs, [ca.densify(o) for o in outputs], names_in, names_out)


class BatchFunction:
    """A CasADi function callable on symbols, single points, or batches of points."""

    def __init__(self, function: ca.Function) -> None:
        self.function = function
        self.native = native_batch(function)
        self._maps: dict[int, ca.Function] = {}

    @property
    def name(self) -> str:
        return self.function.name()

    def mapped(self, n_points: int) -> ca.Function:
        """``Function.map(n_points)``, built once per size and kept."""
        fn = self._maps.get(n_points)
        if fn is None:
            fn = self.function.map(n_points)
            self._maps[n_points] = fn
        return fn

    def __call__(self, *args: Any) -> Any:
        fn = self.function
        if len(args) != fn.n_in():
            raise TimescaleError(
                f"{fn.name()} takes {fn.n_in()} arguments ({', '.join(fn.name_in())}), "
                f"got {len(args)}"
            )
        if any(isinstance(a, _SYMBOLIC) for a in args):
            out = fn(*args)
            return out
        arrays, batch = [], None
        for i, a in enumerate(args):
            arr = np.asarray(a, dtype=float)
            k = fn.size1_in(i)
            if arr.ndim == 0 and k == 1:
                arr = arr.reshape(1)
            if arr.ndim == 1 and arr.shape[0] == k:
                arrays.append(arr)
                continue
            if arr.ndim == 2 and arr.shape[1] == k or (arr.ndim == 1 and k == 1):
                arr = arr.reshape(-1, k)
                if batch is not None and arr.shape[0] != batch:
                    raise TimescaleError(
                        f"{fn.name()}: argument {fn.name_in(i)!r} has {arr.shape[0]} points, "
                        f"but an earlier argument has {batch}"
                    )
                batch = arr.shape[0]
                arrays.append(arr)
                continue
            raise TimescaleError(
                f"{fn.name()}: argument {fn.name_in(i)!r} has shape {arr.shape}, "
                f"expected ({k},) or (N, {k})"
            )
        if self.native is not None:
            n_points = 1 if batch is None else batch
            outs = self.native([np.ascontiguousarray(a) for a in arrays], n_points)
            results = [_from_native(o, fn.size1_out(j), fn.size2_out(j), batch)
                       for j, o in enumerate(outs)]
        elif batch is None:
            outs = fn.call([ca.DM(a) for a in arrays])
            results = [_squeeze(np.array(o), fn.size2_out(j)) for j, o in enumerate(outs)]
        else:
            stacked = [a.T if a.ndim == 2 else np.tile(a[:, None], (1, batch)) for a in arrays]
            outs = self.mapped(batch).call([ca.DM(a) for a in stacked])
            results = [
                _unstack(np.array(o), fn.size1_out(j), fn.size2_out(j), batch)
                for j, o in enumerate(outs)
            ]
        return results[0] if len(results) == 1 else tuple(results)


def _from_native(out: np.ndarray, rows: int, cols: int, batch: int | None) -> np.ndarray:
    """(N, rows*cols) column-major per point -> (N, rows) or (N, rows, cols); no N if unbatched."""
    if cols != 1:
        out = out.reshape(-1, cols, rows).transpose(0, 2, 1)
    return out[0] if batch is None else out


def _squeeze(out: np.ndarray, cols: int) -> np.ndarray:
    return out.reshape(-1) if cols == 1 else out


def _unstack(out: np.ndarray, rows: int, cols: int, batch: int) -> np.ndarray:
    if cols == 1:
        return out.T.copy()
    return out.reshape(rows, batch, cols).transpose(1, 0, 2).copy()
