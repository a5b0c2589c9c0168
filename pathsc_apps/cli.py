"""What every command line shares: help that shows each default, and flags generated from the
settings of :mod:`pathsc.config`.

Light on purpose (no torch, no rclpy): ``scripts/<tool> --help`` imports only this and the
configuration, and starts in well under 2 s.
"""

from __future__ import annotations

import argparse
import re
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, NoReturn

from pathsc.config import ConfigError, Setting, SystemConfig, parse_cell, settings

_ROLE = re.compile(r":[a-z]+:`~?([^`]+)`")


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    """Defaults after every help text (as demo_nodes_py does); the description as written.

    Positional and required arguments and plain switches have no default worth showing.
    """

    def _get_help_string(self, action: argparse.Action) -> str | None:
        # No default worth showing: none, a switch, an empty string; or the help says it
        trivial = action.default in (None, "") or isinstance(action.default, bool)
        if action.required or not action.option_strings or trivial:
            return action.help
        if "(default:" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


def plain(text: str | None) -> str:
    """A docstring as a terminal shows it: no reST roles or double backticks."""
    return _ROLE.sub(r"\1", text or "").replace("``", "").strip()


def make_parser(
    prog: str, doc: str | None, *, summary_only: bool = False
) -> argparse.ArgumentParser:
    """A parser whose description is ``doc`` (its first paragraph with ``summary_only``)."""
    description = plain(doc)
    if summary_only:
        description = description.split("\n\n")[0]
    return OneLineErrors(prog=prog, description=description, formatter_class=HelpFormatter)


def add_comparison_arguments(
    parser: argparse.ArgumentParser,
    source: Callable[[str], tuple[Any, str]],
    metavar: str,
    source_help: str,
) -> None:
    """The flags the sweep comparisons share: the JSON written, how each side was made
    (``--source``, each parsed by ``source`` into a key and its text), and the condition,
    Table I's by default."""
    parser.add_argument("--out", type=Path, required=True, help="the JSON to write")
    parser.add_argument(
        "--source", type=source, action="append", default=[], metavar=metavar, help=source_help
    )
    parser.add_argument("--channel", default="awgn", help="the condition's channel")
    parser.add_argument("--snr-db", type=float, default=12.0, help="the condition's SNR in dB")


class OneLineErrors(argparse.ArgumentParser):
    """An argument error is one line and exit status 2: the usage of a tool with forty flags
    would bury it (``--help`` shows the usage)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def cell(text: str) -> tuple[int, int]:
    """argparse ``type`` of a grid cell ``ROW,COL``."""
    try:
        return parse_cell(text)
    except ValueError as error:
        raise argparse.ArgumentTypeError(
            f"expected ROW,COL with two integers, got {text!r}"
        ) from error


def _value_type(item: Setting) -> Any:
    """argparse ``type``: converts and checks the range, one line on a bad value."""

    def convert(text: str) -> Any:
        try:
            value = item.type(text)
        except (TypeError, ValueError) as error:
            raise argparse.ArgumentTypeError(f"{text!r}: {error}") from error
        if item.choices is None and (error_text := item.check(value)) is not None:
            raise argparse.ArgumentTypeError(f"{text!r} {error_text}")
        return value

    convert.__name__ = getattr(item.type, "__name__", "value")
    return convert


def in_range(kind: type, low: float, high: float) -> Callable[[str], Any]:
    """argparse ``type`` of a plain flag: ``kind`` between ``low`` and ``high``, with one short
    line for a bad value (``choices=range(...)`` would list every allowed value)."""

    def convert(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError as error:
            raise argparse.ArgumentTypeError(f"{text!r} is not a {kind.__name__}") from error
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"{text!r} is outside [{low:g}, {high:g}]")
        return value

    convert.__name__ = kind.__name__
    return convert


def add_settings(
    parser: argparse.ArgumentParser | argparse._ArgumentGroup, items: Iterable[Setting]
) -> None:
    """One flag per setting that has one, with its help, default, range and choices."""
    for item in items:
        if item.flag is None:
            continue
        if item.type is bool:
            parser.add_argument(item.flag, dest=item.name, action="store_true", help=item.help)
            continue
        default = (
            ",".join(map(str, item.default)) if isinstance(item.default, tuple) else item.default
        )
        parser.add_argument(
            item.flag,
            dest=item.name,
            type=_value_type(item),
            default=default,
            choices=item.choices,
            metavar="ROW,COL" if isinstance(item.default, tuple) else None,
            help=item.help,
        )


def add_system_arguments(parser: argparse.ArgumentParser) -> None:
    """The system's parameters (:class:`pathsc.config.SystemConfig`) as flags."""
    add_settings(
        parser.add_argument_group("system parameters (pathsc.config.SystemConfig)"), settings()
    )


def system_config(parser: argparse.ArgumentParser, args: argparse.Namespace) -> SystemConfig:
    """The configuration the flags describe; values that clash end in ``parser.error`` (rc 2)."""
    values = {s.name: getattr(args, s.name) for s in settings() if s.flag is not None}
    try:
        return SystemConfig(**values)
    except ConfigError as error:
        parser.error(str(error))


def cue_fit_parser(
    prog: str, doc: str | None, *, maps: int, held_out: int, hidden: int, out: Path
) -> argparse.ArgumentParser:
    """The command line of a learned cue's fit (``scripts/fit_*``): how many training and
    held-out maps, the hidden width, the model file, and re-measuring a fitted model."""
    parser = make_parser(prog, doc)
    parser.add_argument(
        "--maps",
        type=in_range(int, 1, 1000),
        metavar="N",
        default=maps,
        help="training maps (seeds 10000+, the transceivers' training maps)",
    )
    parser.add_argument(
        "--held-out",
        type=in_range(int, 1, 100),
        metavar="N",
        default=held_out,
        help="held-out maps the figures are measured on (calibration seeds 300+)",
    )
    parser.add_argument(
        "--hidden", type=in_range(int, 1, 1024), metavar="H", default=hidden, help="hidden units"
    )
    parser.add_argument("--out", type=Path, default=out, help="model file to write")
    parser.add_argument(
        "--measure-only",
        action="store_true",
        help="keep the model in --out and measure its held-out figures again",
    )
    return parser
