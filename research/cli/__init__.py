"""The one command-line front end: ``research <command> ...``.

Every command validates its input before doing any work, and a bad value exits with code 2
and a one-line message (argparse's convention), writing nothing. Building the parser imports
no torch, TorchRL or MuJoCo (the commands import them once their arguments passed), so that a
bad argument or ``--help`` answers at once.

- ``tools``: ``model``, ``bench``, ``tune-core``;
- ``trials``: ``walk``, ``push``, the protocols of Figs. 7-10 (flags from their configs),
  ``report``, ``compare``, ``ablate``;
- ``train``: flags from ``TrainConfig``.
"""

from __future__ import annotations

import argparse
import sys

from research.cli import tools, train, trials
from research.cli.tools import model_summary  # noqa: F401  (the model's summary, also for tests)


class Parser(argparse.ArgumentParser):
    """argparse with a one-line refusal: ``research walk: error: ... (research walk --help)``,
    exit 2; the usage block stays in ``--help``."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="research", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    tools.add_parsers(sub)
    trials.add_parsers(sub)
    train.add_parser(sub)
    return parser


def _subparser(parser: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser:
    return next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction)).choices[name]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    if argv[:1] == ["train"]:
        train.refuse_renamed(argv[1:], _subparser(parser, "train").error)
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except Exception as e:
        from research.control.custom import CustomControllerError

        if isinstance(e, CustomControllerError):  # a user's controller that does not keep the contract
            print(f"research: error: {e}", file=sys.stderr)
            return 2
        raise
