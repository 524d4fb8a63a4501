"""The shape of `warehouse/cli/`: one module per command with `register` and `run`, and the rule that
only the CLI and the demo import `curricula` and `api`."""

import argparse
import ast
import importlib
from pathlib import Path

import warehouse
from warehouse.cli import COMMANDS, build_parser

WAREHOUSE = Path(warehouse.__file__).resolve().parent


def test_every_command_is_a_module_with_register_and_run():
    modules = sorted(p.stem for p in (WAREHOUSE / "cli").glob("*.py") if not p.stem.startswith("_"))
    assert sorted(COMMANDS) == modules
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert list(sub.choices) == list(COMMANDS)
    for name in COMMANDS:
        module = importlib.import_module(f"warehouse.cli.{name}")
        assert callable(module.register) and callable(getattr(module, "run", None)), name
        parser = sub.choices[name]
        funcs = {parser.get_default("func")}
        for action in parser._actions:  # commands with subcommands: each one's function lives in the module
            if isinstance(action, argparse._SubParsersAction):
                funcs.update(child.get_default("func") for child in action.choices.values())
        assert all(f is None or f.__module__ == module.__name__ for f in funcs), name


def _imported_packages(path):
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            yield from (alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module.split(".")[0]


def test_only_the_cli_and_the_demo_import_curricula_and_api():
    offenders = []
    for path in sorted(WAREHOUSE.rglob("*.py")):
        rel = path.relative_to(WAREHOUSE)
        if rel.parts[0] == "cli" or rel == Path("demo.py"):
            continue
        bad = {p for p in _imported_packages(path) if p in ("curricula", "api")}
        if bad:
            offenders.append(f"{rel}: {', '.join(sorted(bad))}")
    assert not offenders, offenders
