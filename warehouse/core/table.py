"""The argument table: the env's ~45 step arrays passed to a kernel as one table of addresses.

`step_table` builds it; `step_observe_at` / `step_observe_flat_at` rebuild the arrays in the kernel
(`array_at`, on numba's internal `np_cfarray`) and run the bodies of `step_observe` /
`step_observe_flat`. `ARGUMENT_TABLES` is False where that internal is missing or the JIT is off:
callers then use the plain kernels, which give the same results.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from numba import types
from numba.core.typing import templates as _nb_templates
from numba.extending import intrinsic
from numba.np import arrayobj as _nb_arrayobj

from warehouse.core.arrays import Grid, Rng, State
from warehouse.core.jit import _NO_JIT, hot, inlined
from warehouse.core.observe import step_flat_rows, step_rows

# --------------------------------------------------------------------------- one table for the arguments
# An entry kernel unboxes every array it is handed, one by one (about 9 ns each): the PettingZoo env's
# tick passes ~45 (the `Grid`, `State` and `Rng` tuples, its own buffers), which costs as much as the
# tick's work at a few robots. The `*_at` entry kernels take them as one table instead (`pointer_table`:
# each array's address and shape, made once) and rebuild the same arrays, views of the same memory, in
# the kernel (`array_at`); then they run the same inlined bodies as the kernels they stand for.
_signature: Callable[..., Any] = _nb_templates.signature
# numba's own `carray` code: an internal of numba (0.60-0.68 have it); where a numba lacks it the env
# steps through the plain kernels (`ARGUMENT_TABLES` False), slower but the same.
_np_cfarray: Callable[..., Any] | None = getattr(_nb_arrayobj, "np_cfarray", None)
_c_pointer: Callable[..., Any] = types.CPointer


def _array_at(typingctx: Any, address: Any, shape: Any, dtype: Any) -> Any:
    """`array_at`'s typing and code: the C-contiguous array of `dtype` and `shape` (an int or a tuple) whose data starts at `address`
    (an int64 from `pointer_table`): a view of memory someone else owns, nothing allocated or counted."""
    if isinstance(dtype, types.DType):
        item = dtype.dtype
    elif isinstance(dtype, types.NumberClass):
        item = dtype.instance_type
    else:
        return None
    ndim = len(shape) if isinstance(shape, types.BaseTuple) else 1
    array = types.Array(item, ndim, "C")
    pointer = _c_pointer(item)

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        data = builder.inttoptr(args[0], context.get_value_type(pointer))
        assert _np_cfarray is not None  # `ARGUMENT_TABLES` keeps the `*_at` kernels from compiling without it
        return _np_cfarray(context, builder, _signature(array, pointer, sig.args[1]), [data, args[1]])

    return _signature(array, address, shape, dtype), codegen


array_at: Callable[..., Any] = intrinsic(_array_at)
"""``array_at(address, shape, dtype)`` in a kernel: the array at `address` (`_array_at`)."""


GRID_ARRAYS = ("nbrs", "blocked", "human_forbidden", "static_mask", "dest_cells", "floor", "starts",
               "human_starts", "desk_of", "reverse")
"""The `Grid` fields that are arrays, in order (the rest are its scalars)."""
_TABLE_DTYPES = (
    # Grid
    np.int64, np.bool_, np.bool_, np.int8, np.int64, np.int64, np.int64, np.int64, np.int64, np.int64,
    # State
    np.int64, np.bool_, np.int64, np.int64, np.int64, np.int64, np.int64, np.int64, np.int64, np.int64,
    np.int64, np.int64, np.int64, np.float64, np.int64, np.int64, np.int64, np.int64, np.int64,
    # actions, then the humans' Rng
    np.int64, np.uint64, np.int64, np.float64,
    # which, count, moves, ints, rewards, gone
    np.int64, np.int64, np.uint8, np.int64, np.float64, np.bool_,
)
"""The dtype of every row of a step table (`step_table`), before its last arrays."""
_AT_STEP = len(_TABLE_DTYPES)
"""The first row of a step table after ``gone``: the flat form's three arrays, or the Dict form's masks."""


@inlined
def grid_at(t: np.ndarray, f: np.ndarray) -> Grid:
    """The `Grid` of table rows 0–9 (`GRID_ARRAYS`) and scalars ``f[0:9]``."""
    return Grid(array_at(t[0, 0], (t[0, 1], t[0, 2]), np.int64), array_at(t[1, 0], t[1, 1], np.bool_),
                array_at(t[2, 0], t[2, 1], np.bool_), array_at(t[3, 0], (t[3, 1], t[3, 2]), np.int8),
                array_at(t[4, 0], t[4, 1], np.int64), array_at(t[5, 0], t[5, 1], np.int64),
                array_at(t[6, 0], t[6, 1], np.int64), array_at(t[7, 0], t[7, 1], np.int64),
                array_at(t[8, 0], t[8, 1], np.int64), array_at(t[9, 0], t[9, 1], np.int64),
                int(f[0]), int(f[1]), int(f[2]), f[3], int(f[4]), f[5] != 0.0, f[6], f[7] != 0.0, f[8])


@inlined
def ints_at(t: np.ndarray, k: int) -> Any:
    """Table row k as a 1-D int64 array."""
    return array_at(t[k, 0], t[k, 1], np.int64)


@inlined
def state_at(t: np.ndarray) -> State:
    """The `State` of table rows 10–28."""
    return State(ints_at(t, 10), array_at(t[11, 0], t[11, 1], np.bool_), ints_at(t, 12),
                 array_at(t[13, 0], (t[13, 1], t[13, 2]), np.int64), ints_at(t, 14), ints_at(t, 15), ints_at(t, 16),
                 ints_at(t, 17), ints_at(t, 18), ints_at(t, 19), ints_at(t, 20), ints_at(t, 21), ints_at(t, 22),
                 array_at(t[23, 0], t[23, 1], np.float64), ints_at(t, 24), ints_at(t, 25), ints_at(t, 26),
                 ints_at(t, 27), ints_at(t, 28))


@inlined
def rng_at(t: np.ndarray) -> Rng:
    """The humans' `Rng` of table rows 30–32."""
    return Rng(array_at(t[30, 0], t[30, 1], np.uint64), ints_at(t, 31), array_at(t[32, 0], t[32, 1], np.float64))


@hot
def step_observe_flat_at(t: np.ndarray, f: np.ndarray, out: np.ndarray) -> int:
    """`step_observe_flat` with all its arguments but `out` in one table (`step_table`): the same tick."""
    return step_flat_rows(grid_at(t, f), state_at(t), ints_at(t, 29), rng_at(t), int(f[9]), f[10] != 0.0,
                          ints_at(t, 33), ints_at(t, 34), array_at(t[35, 0], t[35, 1], np.uint8),
                          array_at(t[36, 0], (t[36, 1], t[36, 2]), np.int64), array_at(t[37, 0], t[37, 1], np.float64),
                          array_at(t[38, 0], t[38, 1], np.bool_),
                          array_at(t[39, 0], (t[39, 1], t[39, 2]), np.float32),
                          array_at(t[40, 0], (t[40, 1], t[40, 2]), np.float32), ints_at(t, 41), out)


@hot
def step_observe_at(t: np.ndarray, f: np.ndarray, views: np.ndarray) -> int:
    """`step_observe` with all its arguments but `views` in one table (`step_table`): the same tick."""
    return step_rows(grid_at(t, f), state_at(t), ints_at(t, 29), rng_at(t), int(f[9]), f[10] != 0.0,
                     ints_at(t, 33), ints_at(t, 34), array_at(t[35, 0], t[35, 1], np.uint8),
                     array_at(t[36, 0], (t[36, 1], t[36, 2]), np.int64), array_at(t[37, 0], t[37, 1], np.float64),
                     array_at(t[38, 0], t[38, 1], np.bool_), array_at(t[39, 0], (t[39, 1], t[39, 2]), np.int8),
                     views)


def step_table(call: tuple[Any, ...]) -> tuple[np.ndarray, np.ndarray]:
    """The table and scalars `step_observe_flat_at` / `step_observe_at` take for the arguments `call` of
    `step_observe_flat` / `step_observe` but the last (the tick's fresh block): ``(t, f)``, t one row
    per array (address, first and second dimension), f the scalars as float64.

    The kernels read and write the arrays of `call` through it: the caller keeps `call` (and so every
    array) alive as long as it uses the table, and never calls with a table whose arrays were replaced.
    Raises TypeError unless every array has the dtype the kernels assume and is C-contiguous."""
    g, s, actions, hr, width, with_occ, *tail = call
    arrays = [*(getattr(g, name) for name in GRID_ARRAYS), *s, actions, *hr, *tail]
    flat = len(tail) == 9
    dtypes = (*_TABLE_DTYPES, *((np.float32, np.float32, np.int64) if flat else (np.int8,)))
    if len(arrays) != len(dtypes):
        raise TypeError(f"step_table: expected {len(dtypes)} arrays, got {len(arrays)}")
    t = np.zeros((len(arrays), 3), np.int64)
    for k, (a, dtype) in enumerate(zip(arrays, dtypes, strict=True)):
        if not isinstance(a, np.ndarray) or a.dtype != dtype or not a.flags.c_contiguous or a.ndim > 2:
            raise TypeError(f"step_table: argument row {k} is not a C-contiguous {np.dtype(dtype)} array of at most "
                            f"2 dimensions")
        t[k, 0] = a.ctypes.data
        t[k, 1:1 + a.ndim] = a.shape
    scalars = [g.stage, g.n_desks, g.n_goals, g.reward_k, g.max_steps, g.human_walk, g.human_move_prob,
               g.random_starts, g.wait_cost, width, with_occ]
    return t, np.array(scalars, np.float64)


ARGUMENT_TABLES = not _NO_JIT and _np_cfarray is not None
"""Whether the `*_at` entry kernels run (`step_table`; not as Python: their arrays come from addresses)."""
