"""The policy file: trained Q-tables plus the metadata that makes them reproducible and checkable.

Format (``.npz``, no pickles):

* ``q_tables``: float64 (or, trained with ``q_dtype="float32"``, float32)
  array ``(n_tables, n_states, n_actions)``; robot *i* uses table ``i mod n_tables``
  (one per robot, or one shared); ``n_actions`` is 4 (up, down, left, right)
  or 5 (the same and a wait, `warehouse.sim.WAIT`);
* ``metadata``: uint8 array holding UTF-8 JSON with ``format``
  (``"warehouse-policy"``), ``format_version``, ``layout_text``,
  ``layout_sha256``, ``encoding``, ``encoding_version``, ``hyperparameters``,
  ``strategy``, ``schedule``, ``seed``, ``robots``, ``humans``,
  ``max_steps``, ``max_steps_source`` (``"--max-steps"`` when given, else the
  map's rule, e.g. ``"map: max(200, ceil(3 x L))"``, `warehouse.limits`), ``schedule_source``
  (``"--episodes"``, ``"thesis"``, or the map's rule with L and the factor, e.g.
  ``"map: thesis schedule x max(1, L / 47), L = 235: x5.00"``, `curricula.train.default_schedule`),
  ``schedule_scale`` (that factor, 1 when not scaled), ``init_source`` (``"--init"`` or
  ``"default"``: where ``hyperparameters.init`` came from), ``stage_success`` (per stage: its final moving success
  rate), ``created`` (ISO 8601, UTC), ``training_seconds`` and ``q_dtype``
  (``"float64"`` or ``"float32"``: the dtype of ``q_tables``; files without
  it hold float64), and ``n_actions`` (4 or 5, the width of ``q_tables``); ``priorities``
  (only in a policy trained with priorities, `warehouse.route.Priorities`): ``length``, ``safety``,
  ``energy`` (K_d, K_s, K_t), ``min_dist``, ``obstacles`` (N) and ``human_weight``, the weights that
  shaped its training rewards (`warehouse.core.shaping`), and ``human_reach`` when set (the served planners'
  clearance around humans, `Priorities.human_reach`; it shapes no reward) and ``human_detour`` when set (the
  served planners' time budget for keeping away from people, `Priorities.human_detour`; it shapes no reward).

Versions: format 2 (written now) records ``n_actions`` and
``hyperparameters.wait``; format 1 files (before the wait action) hold 4
actions and no ``wait``, and still load: they read as ``n_actions`` 4 and
``wait`` false, and evaluate and serve as before.

Loading checks every field and refuses a file whose layout, encoding or
array shapes do not match.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
from dataclasses import asdict, dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from warehouse.encoding import ENCODING_VERSION, ENCODINGS, StateEncoding
from warehouse.layout import Layout, LayoutError, parse_layout
from warehouse.qlearning import QLearningConfig
from warehouse.route import Priorities, RouteError

FORMAT = "warehouse-policy"
FORMAT_VERSION = 2
"""Written now; `READ_VERSIONS` are read."""
READ_VERSIONS = (1, 2)
REQUIRED = ("format", "format_version", "layout_text", "layout_sha256", "encoding", "encoding_version",
            "hyperparameters", "strategy", "schedule", "seed", "robots")


class PolicyError(ValueError):
    """A policy file that cannot be used; `field` names the part at fault."""

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.reason = message


@dataclass
class Policy:
    """Q-tables with their metadata, as written by `warehouse train`."""

    q_tables: np.ndarray
    metadata: dict[str, Any]
    layout: Layout

    @property
    def encoding(self) -> StateEncoding:
        return StateEncoding.for_layout(self.metadata["encoding"], self.layout)

    @property
    def hyperparameters(self) -> QLearningConfig:
        return hyperparameters_of(self.metadata)

    @property
    def n_actions(self) -> int:
        """4 (the moves) or 5 (the moves and a wait, `warehouse.sim.WAIT`)."""
        return int(self.q_tables.shape[2])

    @property
    def wait(self) -> bool:
        """Whether the tables have the wait action (the stage-4 world to run them in: ``WarehouseConfig(wait=...)``)."""
        return self.n_actions > 4

    @property
    def priorities(self) -> Priorities | None:
        """The priorities its training rewards were shaped by (None: trained without)."""
        data = self.metadata.get("priorities")
        return None if data is None else Priorities.from_dict(data)

    def table_for(self, robot: int) -> np.ndarray:
        table: np.ndarray = self.q_tables[robot % len(self.q_tables)]
        return table

    @property
    def nbytes(self) -> int:
        return int(self.q_tables.nbytes)

    def to_bytes(self) -> bytes:
        buf = io.BytesIO()
        meta = np.frombuffer(json.dumps(self.metadata, sort_keys=True).encode(), dtype=np.uint8)
        np.savez_compressed(buf, q_tables=self.q_tables, metadata=meta)
        return buf.getvalue()

    def save(self, path: str | Path) -> int:
        """Write the file; returns its size in bytes."""
        data = self.to_bytes()
        Path(path).write_bytes(data)
        return len(data)

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.to_bytes()).hexdigest()


def hyperparameters_of(meta: dict[str, Any]) -> QLearningConfig:
    """The `QLearningConfig` a policy's metadata records; files from before the wait action (no
    ``wait`` entry) were trained without it, and files from before the lifelong stage's own learning
    rate (no ``lifelong_alpha``) ran any lifelong stage with the other stages' (None)."""
    return QLearningConfig(**{"wait": False, "lifelong_alpha": None, **meta["hyperparameters"]})


def make_policy(
    q_tables: np.ndarray,
    layout: Layout,
    hp: QLearningConfig,
    *,
    strategy: str,
    schedule: tuple[int, ...],
    seed: int,
    robots: int,
    humans: int | None,
    max_steps: int,
    stage_success: list[float],
    training_seconds: float,
    max_steps_source: str = "--max-steps",
    priorities: Priorities | None = None,
) -> Policy:
    enc = StateEncoding.for_layout(hp.encoding, layout)
    meta: dict[str, Any] = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "layout_text": layout.text,
        "layout_sha256": layout.sha256,
        "encoding": hp.encoding,
        "encoding_version": ENCODING_VERSION,
        "n_states": enc.n_states,
        "hyperparameters": asdict(hp),
        "strategy": strategy,
        "schedule": list(schedule),
        "seed": seed,
        "robots": robots,
        "humans": humans,
        "max_steps": max_steps,
        "max_steps_source": max_steps_source,
        "stage_success": [round(float(s), 4) for s in stage_success],
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "training_seconds": round(training_seconds, 3),
        "n_actions": int(q_tables.shape[2]),
    }
    if priorities is not None:
        meta["priorities"] = priorities.as_dict()
    dtype = np.float32 if q_tables.dtype == np.float32 else np.float64
    meta["q_dtype"] = np.dtype(dtype).name
    return Policy(q_tables=np.ascontiguousarray(q_tables, dtype=dtype), metadata=meta, layout=layout)


def load_policy_bytes(data: bytes, layout: Layout | None = None) -> Policy:
    """Parse and validate a policy file's bytes; with `layout`, also check it was trained there."""
    if not data.startswith(b"PK"):
        raise PolicyError("file", "not a policy file (.npz): it is not a zip archive")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as npz:
            names = set(npz.files)
            for key in ("q_tables", "metadata"):
                if key not in names:
                    raise PolicyError(key, f"missing from the policy file (it holds {', '.join(sorted(names)) or 'nothing'})")
            q = np.array(npz["q_tables"])
            raw = np.array(npz["metadata"])
    except PolicyError:
        raise
    except Exception as exc:  # zipfile.BadZipFile, ValueError, EOFError, ...
        raise PolicyError("file", f"not a policy file (.npz): {exc}") from None
    try:
        meta = json.loads(raw.astype(np.uint8).tobytes().decode())
    except (UnicodeDecodeError, json.JSONDecodeError, ValueError) as exc:
        raise PolicyError("metadata", f"not valid JSON: {exc}") from None
    if not isinstance(meta, dict):
        raise PolicyError("metadata", "must be a JSON object")
    for key in REQUIRED:
        if key not in meta:
            raise PolicyError(f"metadata.{key}", "missing")
    if meta["format"] != FORMAT:
        raise PolicyError("metadata.format", f"expected {FORMAT!r}, got {meta['format']!r}")
    if meta["format_version"] not in READ_VERSIONS or isinstance(meta["format_version"], bool):
        raise PolicyError("metadata.format_version", f"this version reads formats 1 and {FORMAT_VERSION}, got {meta['format_version']!r}")
    if meta["encoding"] not in ENCODINGS:
        raise PolicyError("metadata.encoding", f"unknown encoding {meta['encoding']!r}")
    if meta["encoding_version"] != ENCODING_VERSION:
        raise PolicyError("metadata.encoding_version", f"this version reads encoding version {ENCODING_VERSION}, got {meta['encoding_version']!r}")
    try:
        own = parse_layout(str(meta["layout_text"]))
    except LayoutError as exc:
        raise PolicyError("metadata.layout_text", str(exc)) from None
    if own.sha256 != meta["layout_sha256"]:
        raise PolicyError("metadata.layout_sha256", "does not match the layout text stored beside it")
    if layout is not None and layout.sha256 != own.sha256:
        raise PolicyError("layout", f"the policy was trained on another layout (sha256 {own.sha256[:12]}…, this one is {layout.sha256[:12]}…)")
    if not isinstance(meta["hyperparameters"], dict):
        raise PolicyError("metadata.hyperparameters", "must be a JSON object")
    try:
        hp = hyperparameters_of(meta)
    except (TypeError, ValueError) as exc:
        raise PolicyError("metadata.hyperparameters", str(exc)) from None
    if meta["format_version"] == 1:
        n_actions: Any = 4
    elif "n_actions" not in meta:
        raise PolicyError("metadata.n_actions", "missing")
    else:
        n_actions = meta["n_actions"]
    if n_actions not in (4, 5) or isinstance(n_actions, bool):
        raise PolicyError("metadata.n_actions", f"must be 4 or 5, got {n_actions!r}")
    if n_actions == 5 and not hp.wait:
        raise PolicyError("metadata.n_actions", "5 actions (with a wait) but hyperparameters.wait is false")
    enc = StateEncoding.for_layout(meta["encoding"], own)
    if q.ndim != 3 or q.shape[1:] != (enc.n_states, n_actions) or q.shape[0] < 1:
        raise PolicyError("q_tables", f"expected shape (tables, {enc.n_states}, {n_actions}) for this layout, encoding "
                                      f"and action set, got {q.shape}")
    if q.dtype.kind != "f":
        raise PolicyError("q_tables", f"expected floating-point values, got {q.dtype}")
    if not np.isfinite(q).all():
        bad = int((~np.isfinite(q)).sum())
        raise PolicyError("q_tables", f"{bad} values are not finite (NaN or infinite)")
    if not isinstance(meta["robots"], int) or meta["robots"] < 1 or math.isnan(meta["robots"]):
        raise PolicyError("metadata.robots", f"must be a positive integer, got {meta['robots']!r}")
    if meta.get("priorities") is not None:
        try:
            Priorities.from_dict(meta["priorities"], "metadata.priorities")
        except (RouteError, TypeError) as exc:
            raise PolicyError("metadata.priorities", str(exc)) from None
    q_dtype = meta.get("q_dtype", "float64")
    if q_dtype not in ("float64", "float32"):
        raise PolicyError("metadata.q_dtype", f"must be float64 or float32, got {q_dtype!r}")
    if q.dtype != np.dtype(q_dtype):
        raise PolicyError("q_tables", f"metadata.q_dtype says {q_dtype}, the array holds {q.dtype}")
    return Policy(q_tables=np.ascontiguousarray(q), metadata=meta, layout=own)


def load_policy(path: str | Path, layout: Layout | None = None) -> Policy:
    try:
        data = Path(path).read_bytes()
    except OSError as exc:
        raise PolicyError("file", f"cannot read {path}: {exc.strerror}") from None
    return load_policy_bytes(data, layout)
