"""Transfer between stages (thesis 3.4.5): inter-task mapping, then threshold and attenuation.

For every state of the new stage, `mapping` names the corresponding state of
the old one. Of that state's Q-values only those strictly above
``threshold × best`` are carried, multiplied by ``attenuation``; the others
keep the new table's initial value. When a state's best value is zero or
negative nothing is carried for it: the old stage learned nothing good
there, and "above 60 % of a non-positive best" would select nothing (best
< 0: every value is ≤ best < 0.6 × best) or every non-negative value of a
state that was never rewarded (best = 0).

Action sets. A stage with the four moves can enter one with a fifth action,
waiting (`warehouse.qlearning.QLearningConfig.wait`: the tuned
configuration waits only where there are dynamic obstacles). The four move
columns transfer as above (threshold and best over the moves, the only
values the old stage has); the wait column then gets **the row's minimum of
the four values just made** (carried or initial). The old stage never
valued waiting, so the rule gives it no optimism: greedy play does not
prefer a wait to any move the old stage valued, and a row that carried
nothing has a wait equal to its moves (all at the initial value). Nor is it
made worse than every move: a wait below all moves would keep the new stage
from ever trying it greedily where all its moves turn out to be bad. The
same widening (`widen`) applies when a 4-action table is reused as is.
A 5-action table cannot enter a 4-action stage (the wait values would be
dropped): that is an error.
"""

from __future__ import annotations

import numpy as np

from warehouse.core import N_MOVES


def widen(table: np.ndarray, n_actions: int) -> np.ndarray:
    """`table` (states, 4 or 5) with `n_actions` columns: a 4-column table gets a wait column holding each
    row's minimum; a table already `n_actions` wide is returned as is; 5 → 4 is an error."""
    have = table.shape[1]
    if have == n_actions:
        return table
    if have == N_MOVES and n_actions == N_MOVES + 1:
        return np.concatenate([table, table.min(axis=1, keepdims=True)], axis=1)
    raise ValueError(f"transfer: cannot carry a {have}-action table into a {n_actions}-action stage "
                     "(only 4 -> 5, adding a wait, or the same action set)")


def transfer_q(
    source: np.ndarray,
    mapping: np.ndarray,
    initial: np.ndarray,
    threshold: float = 0.6,
    attenuation: float = 0.6,
) -> np.ndarray:
    """A new (n_states, n_actions) table: `initial` with the selected, attenuated source values carried over.

    `source` 4 columns and `initial` 5: the moves transfer, then the wait column is the row's minimum
    of the four new move values (module docstring). `source` 5 and `initial` 4: an error.
    """
    if source.ndim != 2 or initial.ndim != 2:
        raise ValueError(f"transfer: tables must be (states, actions), got {source.shape} and {initial.shape}")
    if source.shape[1] != initial.shape[1]:
        if (source.shape[1], initial.shape[1]) != (N_MOVES, N_MOVES + 1):
            raise ValueError(f"transfer: cannot carry a {source.shape[1]}-action table into a {initial.shape[1]}-action "
                             f"stage (only 4 -> 5, adding a wait, or the same action set); got {source.shape} and "
                             f"{initial.shape}")
        moves = transfer_q(source, mapping, initial[:, :N_MOVES], threshold, attenuation)
        return widen(moves, N_MOVES + 1).astype(np.result_type(moves, initial), copy=False)
    if mapping.shape != (initial.shape[0],):
        raise ValueError(f"transfer: mapping has {mapping.shape} entries for {initial.shape[0]} states")
    old = source[mapping]
    best = old.max(axis=1, keepdims=True)
    carry = (best > 0) & (old > threshold * best)
    return np.where(carry, attenuation * old, initial)
