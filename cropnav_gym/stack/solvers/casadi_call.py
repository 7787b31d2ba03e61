"""Calling a casadi Function without copying its arguments."""

from __future__ import annotations

import casadi as ca
import numpy as np


class BufferedCall:
    """A casadi Function called through its copy-free buffer interface.

    A plain call converts every numpy argument to a casadi matrix and back; the buffer reads
    and writes the numpy arrays ``args`` and ``res`` in place (update them with ``[:] =``, never
    rebind them).
    """

    def __init__(self, function: ca.Function) -> None:
        self.function = function
        self.args = {
            name: np.zeros(function.nnz_in(i)) for i, name in enumerate(function.name_in())
        }
        self.res = {
            name: np.zeros(function.nnz_out(i)) for i, name in enumerate(function.name_out())
        }
        self._buffer, self._evaluate = function.buffer()
        # casadi's stubs list the buffer's size as an argument, which its SWIG binding takes from
        # the buffer itself; and numpy's stubs give ndarray the Buffer protocol on 3.12+ only.
        for i, name in enumerate(function.name_in()):
            self._buffer.set_arg(i, memoryview(self.args[name]))  # type: ignore[call-arg, arg-type]
        for i, name in enumerate(function.name_out()):
            self._buffer.set_res(i, memoryview(self.res[name]))  # type: ignore[call-arg, arg-type]

    def __call__(self) -> None:
        self._evaluate()

    def stats(self) -> dict:
        """The solver statistics of the latest buffered call."""
        return self._buffer.stats()
