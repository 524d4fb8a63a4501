"""The `warehouse` command line: train, evaluate, experiment, render, layout, route, benchmark, serve, demo, keys, report.

Importing this package is cheap (no numpy, no matplotlib, no service code): every command
module imports what it needs when it runs, so `warehouse --help` is fast. Each command lives
in its own module (`warehouse.cli.train`, ...) with `register(sub)`, which adds its parser, and
`run(args)`, which runs it. Help texts that show a default computed elsewhere (a library
constant) name it as ``%(key)s`` and register where it comes from with `help_value`; it is
looked up only when that command's help is shown.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from warehouse import numba_cache_dir

# The strategies of thesis Table 12 (curricula.stages.STRATEGY_NAMES, kept here so --help imports nothing).
STRATEGIES: dict[str, str] = {
    "tl-cl": "curriculum (1 robot on empty floor; + shelves; + humans; all robots) with transfer "
             "between stages (thesis best: 900,1400,1800,1900 episodes)",
    "tl": "transfer only: 1 robot among shelves and humans, then transfer to all robots (4000,2000)",
    "cl-homogeneous": "the four curriculum stages, equal lengths, each reusing the previous table (1500 x4)",
    "cl-increasing": "the four stages, growing lengths, table reused as it is (900,1400,1800,1900)",
    "cl-decreasing": "the four stages, shrinking lengths, table reused (1900,1800,1400,900)",
    "rl": "plain Q-learning on the full task from zero tables (6000)",
}
STRATEGY_NAMES = tuple(STRATEGIES)

COMMANDS = ("train", "evaluate", "experiment", "render", "layout", "route", "benchmark", "serve", "demo", "keys",
            "report")
"""The command modules, in the order `warehouse --help` lists them."""


def strategy_help() -> str:
    return "strategies:\n" + "\n".join(f"  {name:<15} {text}" for name, text in STRATEGIES.items())


class UsageError(Exception):
    """A bad command-line value; printed as `warehouse COMMAND: error: ...` with exit code 2."""


# ----------------------------------------------------------------------- help texts
_HELP_VALUES: dict[str, Callable[[], object]] = {}


def help_value(key: str, source: Callable[[], object]) -> None:
    """Let help texts say ``%(key)s`` for the value `source()` returns (called when help is shown)."""
    _HELP_VALUES[key] = source


class Formatter(argparse.RawDescriptionHelpFormatter):
    """Keeps the line breaks of descriptions and examples; adds '(default: X)' where a default is set;
    fills ``%(key)s`` from the values registered with `help_value`."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        no_default = action.default is None or action.default is False or action.default == argparse.SUPPRESS
        if "default" in text or no_default or not action.option_strings:
            return text
        return f"{text} (default: %(default)s)"

    def _expand_help(self, action: argparse.Action) -> str:
        return expand_help(action, self._get_help_string(action), self._prog)


def expand_help(action: argparse.Action, text: str | None = None, prog: str = "warehouse") -> str:
    """`action`'s help text with every ``%(name)s`` filled in (argparse's own names and `help_value`'s)."""
    text = (action.help or "") if text is None else text
    params: dict[str, object] = {**vars(action), "prog": prog}
    for key in re.findall(r"%\((\w+)\)", text):
        if key not in params and key in _HELP_VALUES:
            params[key] = _HELP_VALUES[key]()
    for name, value in list(params.items()):
        if value is argparse.SUPPRESS:
            del params[name]
        elif hasattr(value, "__name__"):
            params[name] = value.__name__
    if params.get("choices") is not None:
        params["choices"] = ", ".join(str(c) for c in params["choices"])  # type: ignore[attr-defined]
    return text % params


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose epilog may be computed when help is shown (`epilog_factory`)."""

    epilog_factory: Callable[[], str] | None = None

    def format_help(self) -> str:
        if self.epilog_factory is not None:
            self.epilog = self.epilog_factory() + (self.epilog or "")
            self.epilog_factory = None
        return super().format_help()


def examples(*lines: str) -> str:
    return "examples:\n" + "\n".join(f"  {line}" for line in lines)


def add_command(parent: Any, name: str, helptext: str, description: str | None = None,
                epilog: str | None = None) -> Parser:
    """Add the (sub)command `name` to the subparsers `parent`, with the house formatter."""
    parser: Parser = parent.add_parser(name, help=helptext, description=description or helptext,
                                       epilog=epilog, formatter_class=Formatter)
    return parser


def add_subcommands(parser: argparse.ArgumentParser, dest: str, metavar: str) -> Any:
    """The subparsers of a command with subcommands (`experiment`, `layout`)."""
    return parser.add_subparsers(dest=dest, required=True, parser_class=Parser, metavar=metavar)


# ----------------------------------------------------------------------- shared helpers
def check_writable(out: Path) -> None:
    """Refuse an output path that cannot be written, before the work that would fill it."""
    parent = out.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"--out: cannot create the folder {parent}: {exc.strerror}") from None
    if out.is_dir():
        raise UsageError(f"--out: {out} is a folder, expected a file name")
    existed = out.exists()
    try:
        with open(out, "ab"):
            pass
    except OSError as exc:
        raise UsageError(f"--out: cannot write {out}: {exc.strerror}") from None
    if not existed:
        out.unlink()


def human_bytes(n: int) -> str:
    size = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if size < 1024 or unit == "GiB":
            return f"{size:.1f} {unit}" if unit != "B" else f"{int(size)} B"
        size /= 1024
    return f"{n} B"


COMPILE_NOTICE = "compiling kernels (first run only) ..."


class _CompileNotice:
    """`warehouse.core.warm_up`'s `notify`: one line on stderr while the kernels compile, finished
    with the seconds it took; nothing when they come from the disk cache."""

    def __init__(self) -> None:
        self.started = False

    def __call__(self, message: str) -> None:
        if not self.started:
            self.started = True
            print(COMPILE_NOTICE, end="", file=sys.stderr, flush=True)
        else:
            seconds = re.search(r"in ([0-9.]+ s)", message)
            print(f" done{' in ' + seconds.group(1) if seconds else ''}, cached in {numba_cache_dir()}",
                  file=sys.stderr, flush=True)


def compile_notice() -> Callable[[str], None]:
    """A fresh `notify` for `warehouse.core.warm_up` / `curricula.train.train_policy` (see `_CompileNotice`)."""
    return _CompileNotice()


def warm_up(dtype: str = "float64") -> None:
    """Load the compiled kernels (compiling them the first time, with the one-line notice)."""
    from warehouse.core import warm_up as core_warm_up

    core_warm_up(compile_notice(), dtype)


def user_error(exc: BaseException) -> str | None:
    """The one-line message for an error caused by the user's input or environment, else None."""
    if isinstance(exc, UsageError | ValueError):  # LayoutError, PolicyError and settings errors are ValueErrors
        return str(exc)
    if isinstance(exc, OSError):
        where = f"{exc.filename}: " if exc.filename else ""
        return f"{where}{exc.strerror or exc}"
    if isinstance(exc, ImportError):
        return f"a module is missing: {exc.name} ({exc}); reinstall with `make install`"
    return None


def _command_parser(parser: argparse.ArgumentParser, args: argparse.Namespace) -> argparse.ArgumentParser:
    """The (sub)parser of the command `args` came from (`warehouse layout show`: the `show` parser)."""
    while True:
        sub = next((a for a in parser._actions if isinstance(a, argparse._SubParsersAction)), None)
        name = getattr(args, sub.dest, None) if sub is not None else None
        if sub is None or name is None:
            return parser
        parser = sub.choices[name]


def _as_option(message: str, parser: argparse.ArgumentParser) -> str:
    """A library error names the parameter (``wait_cost: must be >= 0``); on the command line it is
    shown with the option the user typed (``--wait-cost: must be >= 0``)."""
    head, sep, rest = message.partition(": ")
    if not sep or not head.isidentifier():
        return message
    options: dict[str, str] = {
        a.dest: next(o for o in a.option_strings if o.startswith("--"))
        for a in parser._actions if any(o.startswith("--") for o in a.option_strings)
    }
    return f"{options[head]}: {rest}" if head in options else message


def _version() -> str:
    from warehouse import __version__

    return str(__version__)


# ----------------------------------------------------------------------- parser and main
def build_parser() -> argparse.ArgumentParser:
    from importlib import import_module

    p = Parser(prog="warehouse", description=__doc__.split("\n\n")[0], formatter_class=Formatter,
               epilog=examples("warehouse train --out policy.npz", "warehouse evaluate policy.npz",
                               "warehouse demo", "warehouse layout list", "warehouse SUBCOMMAND --help"))
    p.add_argument("--version", action="store_true", help="print the version and exit")
    sub = p.add_subparsers(dest="command", parser_class=Parser, metavar="SUBCOMMAND")
    for name in COMMANDS:
        import_module(f"warehouse.cli.{name}").register(sub)
    return p


def _quiet_broken_pipe() -> int:
    """The reader of stdout went away (`warehouse layout show X | head -1`): stop quietly.

    Further writes, including the interpreter's final flush, go to /dev/null instead of raising.
    """
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):  # no file descriptor behind sys.stdout (captured in tests)
        pass
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.version:
        print(f"warehouse {_version()}")
        return 0
    if args.command is None:
        parser.print_help()
        return 2
    func = getattr(args, "func", None)
    if func is None:
        parser.parse_args([*(argv if argv is not None else sys.argv[1:]), "--help"])
        return 2
    name = " ".join(x for x in (args.command, getattr(args, "experiment", None),
                                getattr(args, "layout_command", None), getattr(args, "keys_command", None)) if x)
    try:
        rc: int = func(args)
        sys.stdout.flush()  # a closed pipe shows up here rather than at exit
        return rc
    except BrokenPipeError:
        return _quiet_broken_pipe()
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        message = user_error(exc)
        if message is None:
            raise
        message = _as_option(message, _command_parser(parser, args))
        print(f"warehouse {name}: error: {message}", file=sys.stderr)
        return 2
