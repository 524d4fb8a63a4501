"""Write docs/interfaces.md: every `warehouse` command with its options, and every REST route.

The CLI part is read from `warehouse.cli.build_parser()`, the REST part from the service's
OpenAPI document, so the page says what the code does; `tests/cli/test_interfaces_doc.py`
fails when the page and the code part. The policy file's metadata is described by hand in
`POLICY_SECTION` below (a test checks it names every key a trained policy holds).

    .venv/bin/python scripts/interfaces.py            # rewrite docs/interfaces.md
    .venv/bin/python scripts/interfaces.py --check    # exit 1 when the page is out of date
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

DOC = Path(__file__).resolve().parent.parent / "docs" / "interfaces.md"

HEADER = """# Interfaces: the CLI, the REST routes and the policy file

The interfaces users and scripts rely on, as the code has them today. The
CLI and REST sections are generated (`.venv/bin/python scripts/interfaces.py`;
a test fails when they and the code part); the policy-file section is kept by
hand and a test checks that it names every metadata key a trained policy
holds. `../shared/DESIGN.md` lists the same interfaces in brief: every command,
route and metadata entry it names is here, with the options added since.
"""

POLICY_SECTION = """## Policy file

A `.npz` archive (numpy, no pickles) with two entries:

* `q_tables`: float64 (or float32 with `warehouse train --float32`) array of
  shape (tables, states, actions): one table per stage-4 robot, or one shared
  by every robot (`shared_table`); 4 actions (up, down, left, right) in the
  faithful configuration, 5 (a wait added) in the tuned ones.
* `metadata`: a JSON object stored as bytes. Loading checks every entry the
  reader depends on and fails with the name of the bad entry
  (`metadata.n_actions: must be 4 or 5, got 7`).

| key | what it holds |
| --- | --- |
| `format`, `format_version` | `warehouse-policy`, version 2 (version 1, four actions, stays readable) |
| `layout_text`, `layout_sha256` | the layout trained on and its hash; loading against another layout fails |
| `encoding`, `encoding_version`, `n_states` | the state encoding and its size |
| `n_actions` | 4 or 5 (5 only with `hyperparameters.wait`) |
| `q_dtype` | `float64` or `float32` |
| `hyperparameters` | the Q-learning configuration `--config` chose (learning rate and its decay, discount, ε schedule, initialisation, masks, no-reversal, transfer threshold and attenuation, the wait and its cost, …) |
| `strategy`, `schedule`, `schedule_source`, `schedule_scale`, `fleet_scale` | the curriculum strategy, the episodes per stage, where the schedule came from (the map rule or `--episodes`), the map's factor, and the share of it stage 4 ran for a shared table's fleet (1: all of it) |
| `seed`, `robots`, `humans` | the run's seed and the stage-4 robot and human counts |
| `max_steps`, `max_steps_source` | the step limit and where it came from (the map rule or `--max-steps`) |
| `init_source` | the Q-table initialisation and where it came from (the map rule or `--init`) |
| `shared_table`, `shared_table_source` | whether stage 4's robots share one table, and why |
| `wait_cost`, `wait_cost_source` | the cost of a wait in training, and why |
| `lifelong_stage_source`, `lifelong_stage` | why there is or is not a lifelong stage after stage 4; `lifelong_stage` (episodes, ticks per episode, its final deliveries per 100 ticks) only when one ran |
| `stage_success` | training success of each stage |
| `priorities` | only in a policy trained with `--priorities` (or `priorities` in `POST /training-runs`): `length`, `safety`, `energy` (K_d, K_s, K_t of thesis eqs. 3.1-3.3), `min_dist`, `obstacles` (N) and `human_weight`, the weights that shaped its training rewards, and `human_reach` when set (`--human-reach`: the served planners' clearance around humans, no reward); a served fleet on the policy plans with its safety and turn costs (planners `qtable`, `pibt`, `gpibt` and `baseline`) |
| `training_seconds`, `created` | the training time and when the file was written |
"""


def _option_row(action: argparse.Action) -> str:
    from warehouse.cli import expand_help

    names = ", ".join(f"`{o}`" for o in action.option_strings) or f"`{action.dest}`"
    if action.choices is not None and not isinstance(action, argparse._SubParsersAction):
        value = " \\| ".join(str(c) for c in action.choices)
    elif action.nargs == 0:
        value = ""
    else:
        value = str(action.metavar or action.dest.upper())
    default = action.default
    shown = "" if default is None or default is False or default == argparse.SUPPRESS else f"`{default}`"
    text = expand_help(action).replace("|", "\\|").replace("\n", " ")
    return f"| {names} | {value} | {shown} | {text} |"


def _commands(parser: argparse.ArgumentParser, prefix: str) -> list[tuple[str, argparse.ArgumentParser]]:
    out: list[tuple[str, argparse.ArgumentParser]] = [(prefix, parser)]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, child in action.choices.items():
                out.extend(_commands(child, f"{prefix} {name}"))
    return out


def cli_section() -> str:
    from warehouse.cli import build_parser

    lines = ["## CLI `warehouse`", ""]
    for name, parser in _commands(build_parser(), "warehouse"):
        rows = [_option_row(a) for a in parser._actions
                if not isinstance(a, argparse._HelpAction | argparse._SubParsersAction)]
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        lines += [f"### `{name}`", ""]
        if parser.description:
            lines += [parser.description.strip().split("\n\n")[0].replace("\n", " "), ""]
        if subs:
            lines += ["Subcommands: " + ", ".join(f"`{s}`" for a in subs for s in a.choices), ""]
        if rows:
            lines += ["| option | value | default | meaning |", "| --- | --- | --- | --- |", *rows, ""]
    return "\n".join(lines)


def rest_section() -> str:
    from api.app import create_app
    from api.settings import Settings

    spec: dict[str, Any] = create_app(Settings(database_url="sqlite://")).openapi()
    lines = ["## REST", "", f"OpenAPI {spec['openapi']} at `/openapi.json`, docs at `/docs`.", "",
             "| method | path | summary | status codes |", "| --- | --- | --- | --- |"]
    for path in sorted(spec["paths"]):
        for method, op in sorted(spec["paths"][path].items()):
            codes = ", ".join(sorted(op.get("responses", {})))
            summary = str(op.get("summary", "")).replace("|", "\\|")
            lines.append(f"| {method.upper()} | `{path}` | {summary} | {codes} |")
    lines += ["", "Besides these, `WS /fleets/{id}/stream` streams a fleet's ticks (see docs/service.md).", ""]
    return "\n".join(lines)


def planner_section() -> str:
    """The planner protocol and every registered planner with its options, from `warehouse.planners`."""
    import dataclasses
    import inspect

    from warehouse.planners import DEFAULT, PLANNERS, Planner, registry

    def doc(obj: object) -> str:
        return " ".join((inspect.getdoc(obj) or "").split())

    def cell(text: str) -> str:
        return text.replace("|", "\\|")

    chosen = " ".join((registry.__doc__ or "").split("\n\n")[1].split()).rstrip(":")
    lines = ["## Planner protocol", "",
             "`from warehouse.planners import make_planner, DEFAULT, PLANNERS`; "
             "`planner = make_planner(name, free, seed=0, **options)` with `free` a boolean H x W array "
             "(True = traversable); `planner.step(positions, goals, blocked=None)` takes and returns one "
             "`(row, col)` per robot. Unknown names and options are refused with the valid ones listed.", "",
             doc(Planner), "", f"`DEFAULT` is `{DEFAULT}`. {chosen}.", ""]
    for name, spec in PLANNERS.items():
        needs = " Needs `policy=`, a policy trained on the grid." if spec.needs_policy else ""
        lines += [f"### `{name}`", "", spec.summary + needs, "",
                  "| option | type | default | meaning |", "| --- | --- | --- | --- |"]
        docs = spec.option_docs()
        for f in dataclasses.fields(spec.config):
            default = "" if f.default is dataclasses.MISSING else f"`{f.default!r}`"
            lines.append(f"| `{f.name}` | `{cell(str(f.type))}` | {default} | {cell(docs.get(f.name, ''))} |")
        lines.append("")
    return "\n".join(lines)


def render() -> str:
    return "\n".join([HEADER, cli_section(), rest_section(), planner_section(), POLICY_SECTION])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--check", action="store_true", help="exit 1 when docs/interfaces.md is out of date")
    args = ap.parse_args(argv)
    text = render()
    if args.check:
        if not DOC.exists() or DOC.read_text() != text:
            print(f"{DOC} is out of date: run scripts/interfaces.py", file=sys.stderr)
            return 1
        return 0
    DOC.write_text(text)
    print(f"wrote {DOC}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
