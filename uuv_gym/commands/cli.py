"""Command-line interface: ``uuv-gym <subcommand> ...`` (also ``python -m uuv_gym``).

Every subcommand lives in its own module that exposes two functions::

    def add_arguments(parser: argparse.ArgumentParser) -> None: ...
    def run(args: argparse.Namespace) -> int: ...

The modules are imported lazily: only the module of the subcommand that is actually run
is imported (so ``uuv-gym --help`` and the other subcommands keep working if one module,
or one of its optional dependencies, is missing).

Errors: a user error (a bad argument, an input file that cannot be read, an output that
cannot be written) is one line on stderr, ``uuv-gym <command>: error: ...``, and exit
status 2, without a traceback; Ctrl-C stops a command with ``uuv-gym <command>:
interrupted`` and exit status 130, leaving no partial output files.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from dataclasses import dataclass
from types import ModuleType
from typing import Callable, NoReturn, Optional, Protocol, Sequence, cast

from uuv_gym import __version__
from uuv_gym.commands.report import UserError, one_line

__all__ = [
    "SUBCOMMANDS",
    "Subcommand",
    "SubcommandModule",
    "SubcommandUnavailable",
    "UserError",
    "build_parser",
    "main",
]


@dataclass(frozen=True)
class Subcommand:
    """A registered subcommand.

    Attributes
    ----------
    module : str
        Fully qualified name of the module implementing it.
    help : str
        One-line description shown by ``uuv-gym --help``.
    """

    module: str
    help: str


#: Registered subcommands, name -> implementing module (imported on demand).
SUBCOMMANDS: dict[str, Subcommand] = {
    "reproduce": Subcommand(
        "uuv_gym.commands.reproduce",
        "reproduce the paper's Tables 1-2 and Figs. 4-19 (both cases, 3 controllers)",
    ),
    "sweep": Subcommand(
        "uuv_gym.commands.sweep",
        "sweep the OPSMC weights w2/w1, w3/w1 against SMC+DO",
    ),
    "perf": Subcommand(
        "uuv_gym.commands.perf",
        "benchmark the simulation core",
    ),
    "bench": Subcommand(
        "uuv_gym.commands.bench",
        "evaluate controllers and trained policies on named, seeded test suites",
    ),
    "experiment": Subcommand(
        "uuv_gym.commands.experiment",
        "train a grid of trainers x modes x seeds on Ray, evaluate and compare with "
        "opsmc_do (rliable statistics); resumable",
    ),
}


class SubcommandModule(Protocol):
    """The protocol every subcommand module follows."""

    def add_arguments(self, parser: argparse.ArgumentParser) -> None: ...

    def run(self, args: argparse.Namespace) -> int: ...


class SubcommandUnavailable(RuntimeError):
    """Raised when a subcommand's module cannot be imported or breaks the protocol."""


class _Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line on stderr (exit status 2)."""

    def error(self, message: str) -> "NoReturn":
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see {self.prog} --help)\n")


def _load(name: str) -> SubcommandModule:
    """Import the module of subcommand ``name`` and check its protocol.

    Raises
    ------
    SubcommandUnavailable
        If the module (or a dependency of it) is missing, or it lacks ``add_arguments``
        or ``run``.
    """
    spec = SUBCOMMANDS[name]
    try:
        module: ModuleType = importlib.import_module(spec.module)
    except ModuleNotFoundError as exc:
        if exc.name == spec.module:
            raise SubcommandUnavailable(
                f"subcommand {name!r} is not available: its module {spec.module!r} is "
                "missing from this installation of uuv-gym"
            ) from exc
        raise SubcommandUnavailable(
            f"subcommand {name!r} is not available: importing {spec.module!r} failed "
            f"because module {exc.name!r} is missing ({exc})"
        ) from exc
    for attr in ("add_arguments", "run"):
        if not callable(getattr(module, attr, None)):
            raise SubcommandUnavailable(
                f"subcommand {name!r} is not available: module {spec.module!r} does not "
                f"define a function {attr!r}"
            )
    return cast(SubcommandModule, module)


def _selected_subcommand(argv: Sequence[str]) -> Optional[str]:
    """Return the first positional token of ``argv`` (the subcommand name), if any.

    The top-level parser only has flag options (``-h``, ``--version``), so the first
    token not starting with ``-`` is the subcommand.
    """
    for token in argv:
        if token == "--":
            return None
        if not token.startswith("-"):
            return token
    return None


def build_parser(
    load: Optional[str] = None,
) -> tuple[argparse.ArgumentParser, Optional[SubcommandModule]]:
    """Build the argument parser.

    Parameters
    ----------
    load : str, optional
        Name of the subcommand whose module is imported and whose arguments are added;
        the other subcommands are registered with their help line only.

    Returns
    -------
    parser : argparse.ArgumentParser
        The top-level parser.
    module : module or None
        The loaded subcommand module, or ``None`` if ``load`` was not given or is not a
        registered subcommand.

    Raises
    ------
    SubcommandUnavailable
        If the module of ``load`` cannot be imported.
    """
    parser = _Parser(
        prog="uuv-gym",
        description=(
            "Trajectory tracking of an underactuated UUV (PPG guidance, SMC/OPSMC, "
            "disturbance observer; Liu, Zhang, Zhang 2024) with a Rust core."
        ),
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    module: Optional[SubcommandModule] = None
    for name, spec in SUBCOMMANDS.items():
        sub = subparsers.add_parser(name, help=spec.help, description=spec.help)
        if name == load:
            module = _load(name)
            module.add_arguments(sub)
    return parser, module


def main(argv: Optional[list[str]] = None) -> int:
    """Run the ``uuv-gym`` command line.

    Parameters
    ----------
    argv : list of str, optional
        Arguments without the program name; default ``sys.argv[1:]``.

    Returns
    -------
    int
        Exit status: 0 on success, 2 for a usage or user error (:class:`UserError`) or
        an unavailable subcommand, 130 when interrupted (Ctrl-C), otherwise what the
        subcommand returned.
    """
    args_list = list(sys.argv[1:] if argv is None else argv)
    name = _selected_subcommand(args_list)
    try:
        parser, module = build_parser(load=name)
    except SubcommandUnavailable as exc:
        print(f"uuv-gym: error: {exc}", file=sys.stderr)
        return 2
    try:
        args = parser.parse_args(args_list)
    except SystemExit as exc:  # --help, --version or a usage error
        return _exit_code(exc.code)
    if module is None or args.command is None:
        parser.print_help(sys.stderr)
        return 2
    run: Callable[[argparse.Namespace], int] = module.run
    prog = f"uuv-gym {args.command}"
    try:
        return int(run(args))
    except UserError as exc:
        print(f"{prog}: error: {one_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # stdout closed early (e.g. piped into head): not an error
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        return 0


def _exit_code(code: object) -> int:
    """Map a :class:`SystemExit` code to an integer exit status."""
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    print(code, file=sys.stderr)
    return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
