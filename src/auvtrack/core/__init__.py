"""Compiled kernels on plain floats and arrays (numba), wrapped by the typed classes of ``auvtrack``.

Every kernel is compiled with :data:`JIT_OPTIONS`: cached on disk, and IEEE semantics for
division (``error_model='numpy'``), which removes a zero check per division from the hot loop.
"""
import functools

from numba import njit

JIT_OPTIONS = dict(cache=True, error_model="numpy")
jit = functools.partial(njit, **JIT_OPTIONS)
