"""How the core's kernels are compiled: `inlined` helpers, `hot` entry kernels, `compiled` dispatch.

Every kernel is ``@njit(cache=True)`` (compiled on first use, cached on disk); ``NUMBA_DISABLE_JIT=1``
runs the same code as plain Python (`_NO_JIT`).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any, TypeVar

from numba import njit

inlined = njit(cache=True, inline="always")
"""A helper kernel: inlined into its callers (numba IR). A plain call to a small kernel with
branches and loops costs here tens of nanoseconds, more than its work."""
_F = TypeVar("_F", bound=Callable[..., Any])


def hot(fn: _F) -> _F:
    """An entry kernel compiled without numba's reference counting (NRT off): every array it touches
    comes from its arguments (no allocation inside; scratch space is passed in, e.g. `State.work`),
    so nothing needs counting, and the atomic increments and decrements numba would otherwise put
    around every array handed to an inlined helper (half the time of the episode loop) are gone.
    A kernel that allocates (``np.empty``, a copy, an array-to-array slice assignment) fails to
    compile here ("NRT required but not enabled").

    The helpers of greedy play's rules (`break_loop`, `break_wait`, `near_breaker`,
    `within_two_moves`, `hold_back_action`, `wanted_cell`, `give_way_action` and the give-way
    helpers) are `hot` kernels that `play` calls rather than `inlined` ones: they run in greedy
    evaluation only, where a call's cost is small beside the tick, and inlined they would make
    `play`'s first compile much longer. `reset_episode` (once per episode) is one too, for the same
    reason."""
    return njit(cache=True, _nrt=False)(fn)  # type: ignore[call-overload,no-any-return]


def compiled(kernel: Any, args: tuple[Any, ...]) -> Callable[..., Any]:
    """`kernel`'s compiled code for exactly the types of `args` (compiled or loaded from the cache now).

    Calling it skips the dispatcher's type resolution of every argument (microseconds for a few dozen
    arrays): for a caller that passes the same arrays on every call, written in place. It checks no
    types: call it only with arguments of the types of `args`. Under ``NUMBA_DISABLE_JIT=1``: `kernel`.
    """
    if not hasattr(kernel, "compile"):
        return kernel  # type: ignore[no-any-return]
    return kernel.compile(tuple(kernel.typeof_pyval(a) for a in args))  # type: ignore[no-any-return]


_NO_JIT = os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0")
