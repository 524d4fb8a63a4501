"""Random streams: numpy's `Generator` (PCG64) reproduced draw for draw inside the kernels.

The kernels (`uniform`, `integers`, `choice_no_replace`, `block_uniform`) turn raw 64-bit outputs into
exactly the numbers `Generator.random`, `Generator.integers` and `Generator.choice(..., replace=False)`
return; `RawStream` lends a Generator's raw outputs to them and puts it back where they left it; the
humans' child generators' raw outputs (`child_raw`, `children_raw`, `human_streams`) are computed as
numpy's `SeedSequence` spawning and PCG64 seeding compute them.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import numpy as np
from llvmlite import ir as _llvm_ir
from numba import types
from numba.core.typing import templates as _nb_templates
from numba.extending import intrinsic

from warehouse.core.arrays import DRAW_BLOCK, MASK32, SHIFT11, SHIFT32, TO_UNIT, Rng, new_rng
from warehouse.core.jit import _NO_JIT, compiled, hot, inlined


# --------------------------------------------------------------------------- random numbers
# The kernels pass arrays as arguments, not NamedTuples: numba reference-counts an array taken
# out of a tuple on every use, which in a hot loop costs a hundred times the work itself. Only the
# entry points (`play`, `step`, `reset`, ...) unpack the tuples, once per call.
@inlined
def next64(raw: np.ndarray, st: np.ndarray) -> Any:
    """The next raw output. Past the end of the block the index keeps counting (`RawStream.check`
    raises) and the last output is repeated: a branch here would cost more than the draw."""
    p = st[0]
    st[0] = p + 1
    return raw[min(p, raw.size - 1)]


@inlined
def next32(raw: np.ndarray, st: np.ndarray) -> Any:
    """PCG64's 32-bit draw: the low half of a fresh output, then its buffered high half."""
    if st[1]:
        st[1] = 0
        return np.uint64(st[2])
    v = next64(raw, st)
    st[1] = 1
    st[2] = np.int64(v >> SHIFT32)
    return v & MASK32


@inlined
def uniform(raw: np.ndarray, st: np.ndarray) -> float:
    """`Generator.random()`: a float64 in [0, 1) from one raw output."""
    return float(next64(raw, st) >> SHIFT11) * TO_UNIT


@inlined
def integers(raw: np.ndarray, st: np.ndarray, n: int) -> Any:
    """`Generator.integers(n)` (n < 2**32): Lemire's bounded draw on 32-bit halves, as numpy does."""
    if n <= 1:
        return 0
    excl = np.uint64(n)
    m = next32(raw, st) * excl
    left = m & MASK32
    if left < excl:
        threshold = (MASK32 - np.uint64(n - 1)) % excl
        while left < threshold:
            m = next32(raw, st) * excl
            left = m & MASK32
    return np.int64(m >> SHIFT32)


@inlined
def choice_no_replace(raw: np.ndarray, st: np.ndarray, pop: int, size: int, out: np.ndarray) -> None:
    """`Generator.choice(pop, size, replace=False)` into `out[:size]` (Floyd's algorithm or a tail shuffle)."""
    choice_into(raw, st, pop, size, out, np.empty(pop, np.int64))


@inlined
def choice_into(raw: np.ndarray, st: np.ndarray, pop: int, size: int, out: np.ndarray, idx: np.ndarray) -> None:
    """`choice_no_replace` with `idx` (at least `pop` entries) as scratch space."""
    if pop > 10000 and size > pop // 50:
        for q in range(pop):
            idx[q] = q
        for i in range(pop - 1, max(pop - size, 1) - 1, -1):
            j = integers(raw, st, i + 1)
            idx[i], idx[j] = idx[j], idx[i]
        for q in range(size):
            out[q] = idx[pop - size + q]
        return
    for j in range(pop - size, pop):
        val = integers(raw, st, j + 1)
        k = j - pop + size
        for q in range(k):
            if out[q] == val:
                val = j
                break
        out[k] = val
    for i in range(size - 1, 0, -1):
        j = integers(raw, st, i + 1)
        out[i], out[j] = out[j], out[i]


@inlined
def block_uniform(raw: np.ndarray, st: np.ndarray, block: np.ndarray) -> Any:
    """The learner's stream: uniforms fetched DRAW_BLOCK at a time from the same raw outputs."""
    i = st[4]
    if i >= block.size:
        for k in range(block.size):
            block[k] = uniform(raw, st)
        i = 0
    st[4] = i + 1
    return block[i]


# --------------------------------------------------------------------------- child generators
# The humans of each episode walk on a child generator (`Generator.spawn`, one per reset): a
# `SeedSequence` child of the trainer's generator seeding a PCG64. The kernels below compute a
# child's raw outputs as numpy does (`SeedSequence.generate_state`, `pcg64_set_seed`, the XSL-RR
# output of the 128-bit LCG), so the trainer only advances the parent's spawn count.
_INIT_A, _MULT_A = np.uint64(0x43B0D7E5), np.uint64(0x931E8875)
_INIT_B, _MULT_B = np.uint64(0x8B51F9DD), np.uint64(0x58F38DED)
_MIX_L, _MIX_R = np.uint64(0xCA01F9DD), np.uint64(0x4973F715)
_XSHIFT = np.uint64(16)
_PCG_MUL_HI, _PCG_MUL_LO = np.uint64(2549297995355413924), np.uint64(4865540595714422341)
_ONE = np.uint64(1)
_SHIFT63, _SHIFT58, _SHIFT64_MASK = np.uint64(63), np.uint64(58), np.uint64(63)


@inlined
def _hashmix(value: Any, hc: np.ndarray) -> Any:
    value = (value ^ hc[0]) & MASK32
    hc[0] = (hc[0] * _MULT_A) & MASK32
    value = (value * hc[0]) & MASK32
    return value ^ (value >> _XSHIFT)


@inlined
def _mix(x: Any, y: Any) -> Any:
    result = ((_MIX_L * x) - (_MIX_R * y)) & MASK32
    return result ^ (result >> _XSHIFT)


_PCG_MUL = (int(_PCG_MUL_HI) << 64) | int(_PCG_MUL_LO)
_signature: Callable[..., Any] = _nb_templates.signature
_uni_tuple: Callable[..., Any] = types.UniTuple
_MASK64 = (1 << 64) - 1


def _pcg_next_typing(typingctx: Any, hi: Any, lo: Any, inc_hi: Any, inc_lo: Any) -> Any:
    """`_pcg_next`'s typing and code: one 128-bit multiply and add (LLVM's i128: a few instructions,
    where 64-bit halves took a dozen multiplies)."""
    if not all(a == types.uint64 for a in (hi, lo, inc_hi, inc_lo)):
        return None
    pair = _uni_tuple(types.uint64, 2)

    def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
        i64, i128 = _llvm_ir.IntType(64), _llvm_ir.IntType(128)
        sixty_four = _llvm_ir.Constant(i128, 64)

        def join(high: Any, low: Any) -> Any:
            return builder.or_(builder.shl(builder.zext(high, i128), sixty_four), builder.zext(low, i128))

        state = builder.add(builder.mul(join(args[0], args[1]), _llvm_ir.Constant(i128, _PCG_MUL)),
                            join(args[2], args[3]))
        return context.make_tuple(builder, pair, [builder.trunc(builder.lshr(state, sixty_four), i64),
                                                  builder.trunc(state, i64)])

    return _signature(pair, hi, lo, inc_hi, inc_lo), codegen


def _pcg_next_python(hi: Any, lo: Any, inc_hi: Any, inc_lo: Any) -> tuple[Any, Any]:
    """`_pcg_next` as Python (``NUMBA_DISABLE_JIT=1``), on Python ints."""
    state = (((int(hi) << 64) | int(lo)) * _PCG_MUL + ((int(inc_hi) << 64) | int(inc_lo))) & ((1 << 128) - 1)
    return np.uint64(state >> 64), np.uint64(state & _MASK64)


_pcg_next: Callable[..., tuple[Any, Any]] = (
    _pcg_next_python if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0") else intrinsic(_pcg_next_typing))
"""``_pcg_next(hi, lo, inc_hi, inc_lo)``: PCG64's next state (hi, lo) = state · multiplier + increment
(mod 2**128), all uint64."""


@inlined
def _pcg_step(s: np.ndarray) -> None:
    """state = state · multiplier + increment (mod 2**128); `s` = [state hi, state lo, inc hi, inc lo]."""
    s[0], s[1] = _pcg_next(s[0], s[1], s[2], s[3])


@inlined
def child_raw(prefix: np.ndarray, child: int, pool: np.ndarray, s: np.ndarray, out: np.ndarray) -> None:
    """The first ``out.size`` raw outputs of ``PCG64(SeedSequence(entropy, spawn_key=key + (child,)))``.

    `prefix`: the child's assembled entropy without the last word (uint64 holding uint32 words: the
    parent's entropy padded to the pool size, then its spawn key); `child` < 2**32 the last word.
    `pool` (pool size,) and `s` (4,) uint64 scratch.
    """
    n_pool = pool.size
    n_ent = prefix.size + 1
    hc = s[0:1]
    hc[0] = _INIT_A
    for i in range(n_pool):
        w = np.uint64(0)
        if i < n_ent:
            w = prefix[i] if i < prefix.size else np.uint64(child)
        pool[i] = _hashmix(w, hc)
    for i_src in range(n_pool):
        for i_dst in range(n_pool):
            if i_src != i_dst:
                pool[i_dst] = _mix(pool[i_dst], _hashmix(pool[i_src], hc))
    for i_src in range(n_pool, n_ent):
        w = prefix[i_src] if i_src < prefix.size else np.uint64(child)
        for i_dst in range(n_pool):
            pool[i_dst] = _mix(pool[i_dst], _hashmix(w, hc))
    # generate_state(4, uint64): 8 uint32 words cycling over the pool, paired little-endian.
    h = _INIT_B
    words = np.uint64(0)
    seed_hi = seed_lo = inc_hi = inc_lo = np.uint64(0)
    for k in range(8):
        v = (pool[k % n_pool] ^ h) & MASK32
        h = (h * _MULT_B) & MASK32
        v = (v * h) & MASK32
        v = v ^ (v >> _XSHIFT)
        if k % 2 == 0:
            words = v
        else:
            words = words | (v << SHIFT32)
            if k == 1:
                seed_hi = words
            elif k == 3:
                seed_lo = words
            elif k == 5:
                inc_hi = words
            else:
                inc_lo = words
    # pcg64_set_seed: inc = (initseq << 1) | 1; state = 0; step; state += initstate; step.
    s[2] = (inc_hi << _ONE) | (inc_lo >> _SHIFT63)
    s[3] = (inc_lo << _ONE) | _ONE
    s[0] = np.uint64(0)
    s[1] = np.uint64(0)
    _pcg_step(s)
    lo = s[1] + seed_lo
    s[0] = s[0] + seed_hi + (_ONE if lo < s[1] else np.uint64(0))
    s[1] = lo
    _pcg_step(s)
    hi, lo, inc_hi, inc_lo = s[0], s[1], s[2], s[3]  # the state in locals: out and s may alias as far as LLVM knows
    for k in range(out.size):
        hi, lo = _pcg_next(hi, lo, inc_hi, inc_lo)
        x = hi ^ lo
        rot = hi >> _SHIFT58
        out[k] = (x >> rot) | (x << ((np.uint64(64) - rot) & _SHIFT64_MASK))
    s[0], s[1] = hi, lo


@hot
def children_raw(prefix: np.ndarray, first: int, pool: np.ndarray, s: np.ndarray, out: np.ndarray) -> None:
    """Row e of `out`: the raw outputs of child ``first + e`` (`child_raw`, entry point)."""
    for e in range(out.shape[0]):
        child_raw(prefix, first + e, pool, s, out[e])


def pcg64(gen: np.random.Generator) -> np.random.PCG64:
    """`gen`'s bit generator, which must be PCG64 (the streams the kernels reproduce)."""
    bg = gen.bit_generator
    if not isinstance(bg, np.random.PCG64):
        raise TypeError(f"rng: the compiled core reproduces PCG64 streams only, got {type(bg).__name__}")
    return bg


def check_read(st: np.ndarray, size: int) -> None:
    """Raise if the kernels read past the `size` raw outputs lent to them (position `st[0]`)."""
    if st[0] > size:
        raise RuntimeError("rng: the compiled core ran out of reserved random numbers (a bug: please report)")


def put_back(bg: np.random.PCG64, st: np.ndarray, size: int) -> None:
    """After the kernels read `st[0]` of `size` raw outputs drawn from `bg`: rewind `bg` to just after
    the last one read and restore the 32-bit half they left buffered (`st[1]`, `st[2]`), so its
    Generator continues exactly as if it had been drawn from directly."""
    check_read(st, size)
    ahead = size - int(st[0])
    if ahead:
        bg.advance(-ahead)
    state = bg.state
    state["has_uint32"] = int(st[1])
    state["uinteger"] = int(st[2])
    bg.state = state


class RawStream:
    """Lends a PCG64 `Generator`'s raw outputs to the kernels and puts the Generator back in step.

    `reserve(k)` makes sure `rng` holds at least k unread raw outputs (drawing
    more from the bit generator); `sync()` rewinds the bit generator to just
    after the last output the kernels read and restores the 32-bit half they
    left buffered, so the Generator continues exactly as if it had been
    drawn from directly.
    """

    def __init__(self, gen: np.random.Generator, refill: int = 1 << 16) -> None:
        self.refill = refill
        """Raw outputs drawn at a time (at least): large for long runs, small for a few draws."""
        bg = pcg64(gen)
        self.gen = gen
        self._bg = bg
        state = bg.state
        self.rng = new_rng(None, int(state["has_uint32"]), int(state["uinteger"]))

    def reserve(self, k: int) -> Rng:
        r = self.rng
        at = int(r.st[0])
        left = r.raw.size - at
        if left < k:
            fresh = self._bg.random_raw(max(k - left, self.refill))
            r.st[0] = 0
            self.rng = Rng(np.concatenate([r.raw[at:], fresh]), r.st, r.block)
        return self.rng

    def check(self) -> None:
        check_read(self.rng.st, self.rng.raw.size)

    def sync(self) -> None:
        r = self.rng
        put_back(self._bg, r.st, r.raw.size)
        r.st[0] = 0
        self.rng = Rng(np.zeros(0, np.uint64), r.st, r.block)


def reset_reserve(n_robots: int) -> int:
    """Raw outputs a reset may read: two per integer draw, with room for many rejections."""
    return 64 * n_robots + 256


def episode_reserve(n_robots: int, max_steps: int) -> int:
    """Raw outputs one learning episode may read: its reset, and whole blocks of the action stream."""
    return reset_reserve(n_robots) + DRAW_BLOCK * (-(-2 * n_robots * max_steps // DRAW_BLOCK) + 1)


def human_raw_count(n_humans: int, max_steps: int, lifelong_robots: int = 0) -> int:
    """Raw outputs the humans' walk can read in one episode: two per human and tick at most; in
    lifelong mode also one per robot and tick for the next tasks' goals (a task takes 2 ticks at least)."""
    return 2 * n_humans * max_steps + lifelong_robots * max_steps + 1


def human_streams(gen: np.random.Generator, episodes: int, n_humans: int, max_steps: int,
                  lifelong_robots: int = 0, out: np.ndarray | None = None) -> np.ndarray:
    """(episodes, k) raw outputs of the next `episodes` child generators of `gen` (one spawned per reset).

    The children's streams are computed by `children_raw`; the parent's `SeedSequence` spawns them
    only to advance its count, as `Generator.spawn` would. `lifelong_robots` > 0: room for the goals
    that many lifelong robots draw (`human_raw_count`). `out`, if given (C-contiguous uint64 of
    that shape), is filled and returned.
    """
    drawn = n_humans or lifelong_robots
    width = human_raw_count(n_humans, max_steps, lifelong_robots) if drawn else 1
    seed_seq = gen.bit_generator.seed_seq  # Generator.spawn spawns from it: same children, no Generators
    if out is None:
        out = np.empty((episodes, width), np.uint64)
    if not drawn:
        seed_seq.spawn(episodes)  # type: ignore[attr-defined]  # one child per reset, as before
        out[:] = 0
        return out
    first = int(seed_seq.n_children_spawned)  # type: ignore[attr-defined]
    children = seed_seq.spawn(episodes)  # type: ignore[attr-defined]
    if not child_streams(seed_seq, first, out):  # not a plain SeedSequence: numpy's own way
        for e, child in enumerate(children):
            out[e] = np.random.PCG64(child).random_raw(width)
    return out


def child_streams(seed_seq: Any, first: int, out: np.ndarray) -> bool:
    """Row e of `out` (C-contiguous uint64): the first raw outputs of the PCG64 seeded by child
    ``first + e`` of `seed_seq`, as ``PCG64(seed_seq.spawn(...)[e]).random_raw(width)`` gives them,
    without spawning anything (`children_raw`). False, and `out` untouched, when `seed_seq` is not a
    plain `numpy.random.SeedSequence` or the child indices pass 2**32 (numpy's own way is needed)."""
    prefix = _child_prefix(seed_seq)
    if prefix is None or first + out.shape[0] >= 1 << 32:
        return False
    args = (prefix, first, np.empty(int(seed_seq.pool_size), np.uint64), np.empty(4, np.uint64), out)
    if _NO_JIT:  # as Python, numpy's uint64 scalars warn where the compiled code wraps around silently
        with np.errstate(over="ignore"):
            children_raw(*args)
    else:
        global _children_raw  # noqa: PLW0603 - looked up once: the argument types never change
        if _children_raw is None:
            _children_raw = compiled(children_raw, args)
        _children_raw(*args)
    return True


_children_raw: Callable[..., None] | None = None


_PREFIXES: dict[int, tuple[Any, np.ndarray]] = {}


def _child_prefix(seed_seq: Any) -> np.ndarray | None:
    """A child's assembled entropy but its last word (`child_raw`), for a `numpy.random.SeedSequence`."""
    hit = _PREFIXES.get(id(seed_seq))
    if hit is not None and hit[0] is seed_seq:
        return hit[1]
    if type(seed_seq) is not np.random.SeedSequence:
        return None
    try:
        from numpy.random.bit_generator import _coerce_to_uint32_array  # type: ignore[attr-defined]  # noqa: PLC0415
    except ImportError:
        return None
    run = _coerce_to_uint32_array(seed_seq.entropy)
    if len(run) < seed_seq.pool_size:
        run = np.concatenate([run, np.zeros(seed_seq.pool_size - len(run), np.uint32)])
    key = _coerce_to_uint32_array(seed_seq.spawn_key) if seed_seq.spawn_key else np.zeros(0, np.uint32)
    prefix = np.concatenate([run, key]).astype(np.uint64)
    if len(_PREFIXES) > 256:
        _PREFIXES.clear()
    _PREFIXES[id(seed_seq)] = (seed_seq, prefix)
    return prefix
