"""Transfer between stages (thesis 3.4.5): inter-task mapping, then threshold and attenuation.

For every state of the new stage, `mapping` names the corresponding state of
the old one. Of that state's Q-values only those strictly above
``threshold × best`` are carried, multiplied by ``attenuation``; the others
keep the new table's initial value. When a state's best value is zero or
negative nothing is carried for it: the old stage learned nothing good
there, and "above 60 % of a non-positive best" would select nothing (best
< 0: every value is ≤ best < 0.6 × best) or every non-negative value of a
state that was never rewarded (best = 0).
"""

from __future__ import annotations

import numpy as np


def transfer_q(
    source: np.ndarray,
    mapping: np.ndarray,
    initial: np.ndarray,
    threshold: float = 0.6,
    attenuation: float = 0.6,
) -> np.ndarray:
    """A new (n_states, n_actions) table: `initial` with the selected, attenuated source values carried over."""
    if source.ndim != 2 or initial.ndim != 2 or source.shape[1] != initial.shape[1]:
        raise ValueError(f"transfer: tables must be (states, actions), got {source.shape} and {initial.shape}")
    if mapping.shape != (initial.shape[0],):
        raise ValueError(f"transfer: mapping has {mapping.shape} entries for {initial.shape[0]} states")
    old = source[mapping]
    best = old.max(axis=1, keepdims=True)
    carry = (best > 0) & (old > threshold * best)
    return np.where(carry, attenuation * old, initial)
