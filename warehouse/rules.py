"""The rules of greedy play: the four thresholds that let a trained policy's greedy moves out of
loops, endless waits and head-on meetings (evaluation only, never in training).

`GreedyRules` travels as one object from the CLI and the experiments through
`warehouse.evaluation.evaluate` and `warehouse.qlearning.run_episodes` to the compiled episode loop,
which unpacks it into ints at the kernel boundary (`warehouse.core.new_learner`). The kernels are
`warehouse.core.break_loop`, `break_wait`, `give_way_action` and `hold_back_action`; the defaults of
evaluation are `warehouse.evaluation.default_rules`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from numbers import Integral


@dataclass(frozen=True)
class GreedyRules:
    """Thresholds of the greedy-play rules; each is a count (ticks or visits), 0 turns the rule off.

    The default is every rule off: the thesis's plain greedy play. Order within a tick: holding back
    first, then giving way, then wait breaking, then loop breaking (`warehouse.core.play`).
    """

    loop_break: int = 0
    """A robot about to enter a cell it has entered this many times this leg takes the allowed move to
    its least-visited neighbour instead (`warehouse.core.break_loop`); 0: off."""
    wait_break: int = 0
    """A robot whose greedy choice is the wait after this many waits in a row takes its best allowed
    move instead, when it has one (`warehouse.core.break_wait`); 0: off."""
    give_way: int = 0
    """Two robots facing each other, one of them after this many waits in a row: one steps off the
    other's route until it has passed (`warehouse.core.give_way_action`); 0: off."""
    hold_back: int = 0
    """A robot whose greedy move brings it no nearer its destination while a neighbour is contested
    waits instead, up to this many ticks in a row (`warehouse.core.hold_back_action`); 0: off."""

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, Integral):
                raise TypeError(f"GreedyRules.{f.name}: expected an int (0: off), got {value!r}")
            if value < 0:
                raise ValueError(f"GreedyRules.{f.name}: must be >= 0, got {value} (0: off)")
            object.__setattr__(self, f.name, int(value))  # numpy integers become plain ints

    @classmethod
    def off(cls) -> GreedyRules:
        """Every rule off: the plain greedy policy (the thesis's evaluation, as Table 12 uses)."""
        return cls()

    @property
    def any_on(self) -> bool:
        """Whether some rule is on (then the episode loop needs the shortest-path distances)."""
        return any(getattr(self, f.name) > 0 for f in fields(self))

    def as_dict(self) -> dict[str, int]:
        """The four thresholds by name (the keys of `warehouse evaluate --json` and the REST results)."""
        return asdict(self)


RULE_NAMES: tuple[str, ...] = tuple(f.name for f in fields(GreedyRules))
"""The fields of `GreedyRules`, in order."""
