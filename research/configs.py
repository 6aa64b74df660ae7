"""Config dataclasses as the one source of command-line flags, and a generic ``from_dict``.

Every run and protocol of this codebase is described by a frozen dataclass whose fields carry a
docstring (a string literal directly under the field, CleanRL's ``Args`` style). This module
reads those docstrings and turns the fields into ``argparse`` flags, so that a flag's name,
default and help have one home: the field.

- ``add_flags(parser, Config)``: one flag per field, ``--field-name`` (``metadata={"flag":
  "--name"}`` where the established spelling differs; ``"parse"``: a parser of the flag's text
  where the type's own does not fit; ``"choices"``; ``"cli": False`` for no flag), the field's
  docstring as help, its
  default shown but not set (an absent flag leaves the config's default in place). Nested
  dataclass fields are flattened (their fields get flags of their own); ``exclude`` drops
  fields that are derived from others.
- ``from_flags(Config, namespace, base)``: ``base`` with every flag that was given replaced.
- ``from_dict(Config, data)``: a (nested) dataclass from ``asdict`` output (JSON lists back
  to tuples); unknown keys are an error naming them.

Stdlib only: the command line builds its parser without importing torch, so that a bad
argument is refused at once.
"""

from __future__ import annotations

import argparse
import ast
import dataclasses
import inspect
import math
import textwrap
import types
import typing
from functools import cache


class ConfigError(ValueError):
    """A config that breaks one of its rules; the message is one line naming the flag."""


def flag_name(f: dataclasses.Field) -> str:
    """The command-line spelling of a field: its metadata's ``flag``, else ``--field-name``."""
    return f.metadata.get("flag", "--" + f.name.replace("_", "-"))


def field_flag(cls, name: str) -> str:
    """The command-line spelling of ``cls``'s field ``name`` (``flag_name``)."""
    return flag_name(next(f for f in dataclasses.fields(cls) if f.name == name))


@cache
def field_docs(cls) -> dict[str, str]:
    """The docstring under each field of a dataclass (its class body read with ``ast``)."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            body = ast.parse(textwrap.dedent(inspect.getsource(klass))).body[0].body
        except (OSError, TypeError):
            continue
        for node, nxt in zip(body, body[1:]):
            if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name) and isinstance(nxt, ast.Expr)
                    and isinstance(nxt.value, ast.Constant) and isinstance(nxt.value.value, str)):
                docs[node.target.id] = " ".join(nxt.value.value.split())
    return docs


def _strip_optional(tp):
    """(the type without ``None``, whether ``None`` was allowed)."""
    args = typing.get_args(tp)
    if typing.get_origin(tp) in (typing.Union, types.UnionType) and type(None) in args:
        rest = [a for a in args if a is not type(None)]
        return (rest[0] if len(rest) == 1 else typing.Union[tuple(rest)]), True
    return tp, False


def _scalar_parser(tp, flag: str):
    if tp is bool:
        raise TypeError("bools are switches")
    if tp not in (int, float, str):
        raise TypeError(f"{flag}: no parser for {tp}")

    def parse(text: str):
        if tp is str:
            return text
        try:
            value = tp(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not {'an integer' if tp is int else 'a number'}: {text!r}") from None
        if tp is float and not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"must be finite, got {text}")
        return value

    return parse


def value_parser(tp, flag: str):
    """A parser of one flag's text for a field type: int, float (finite), str, a fixed tuple
    (``A:B``), a variable tuple (``A,B,...``), any of them optional (``none`` for None)."""
    tp, optional = _strip_optional(tp)
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is tuple:
        variable = len(args) == 2 and args[1] is Ellipsis
        item = _scalar_parser(args[0], flag)
        sep, count = (",", None) if variable else (":", len(args))

        def parse_tuple(text: str):
            if optional and text.lower() == "none":
                return None
            parts = [p for p in text.split(sep)]
            if count is not None and len(parts) != count:
                shape = sep.join(["X"] * count)
                raise argparse.ArgumentTypeError(f"expected {shape}, got {text!r}")
            if not parts or any(p == "" for p in parts):
                raise argparse.ArgumentTypeError(f"expected a {sep}-separated list, got {text!r}")
            return tuple(item(p) for p in parts)

        return parse_tuple
    scalar = _scalar_parser(tp, flag)

    def parse(text: str):
        if optional and text.lower() == "none":
            return None
        return scalar(text)

    return parse


def _show(value) -> str:
    if isinstance(value, tuple):
        return ",".join(str(v) for v in value) if len(value) != 2 else f"{value[0]}:{value[1]}"
    return str(value)


def add_flags(parser: argparse.ArgumentParser, cls, exclude: typing.Iterable[str] = (), defaults=None) -> None:
    """A flag for every field of ``cls`` (nested dataclasses flattened) except ``exclude``
    (field names; a nested field as ``"env.num_envs"`` or by its own name). ``defaults``: an
    instance whose values the help shows (default: ``cls()``)."""
    exclude = set(exclude)
    defaults = cls() if defaults is None else defaults
    docs, hints = field_docs(cls), typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name in exclude or f.metadata.get("cli") is False:
            continue
        value = getattr(defaults, f.name)
        if dataclasses.is_dataclass(hints[f.name]):
            inner = {e.split(".", 1)[1] for e in exclude if e.startswith(f.name + ".")} | exclude
            add_flags(parser, hints[f.name], inner, value)
            continue
        flag, tp = flag_name(f), hints[f.name]
        helptext = f.metadata.get("help", docs.get(f.name, "")).replace("%", "%%")
        choices = f.metadata.get("choices")
        if tp is bool:
            parser.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction,
                                default=argparse.SUPPRESS,
                                help=f"{helptext} (default {f.metadata.get('show', 'on' if value else 'off')})")
            continue
        parse = f.metadata.get("parse") or value_parser(tp, flag)
        if choices:
            inner_parse = parse

            def parse(text, inner_parse=inner_parse, choices=tuple(choices)):
                v = inner_parse(text)
                if v not in choices:
                    raise argparse.ArgumentTypeError(f"invalid choice {text!r}; choose from {', '.join(map(str, choices))}")
                return v
        metavar = "{" + ",".join(map(str, choices)) + "}" if choices else flag.lstrip("-").upper().replace("-", "_")
        parser.add_argument(flag, dest=f.name, type=parse, default=argparse.SUPPRESS,
                            metavar=f.metadata.get("metavar", metavar), help=f"{helptext} (default {f.metadata.get('show', _show(value))})")


def given_flags(cls, namespace: argparse.Namespace, exclude: typing.Iterable[str] = ()) -> dict:
    """The fields of ``cls`` (nested ones as nested dicts) whose flags were given."""
    out: dict = {}
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name in exclude:
            continue
        if dataclasses.is_dataclass(hints[f.name]):
            inner = given_flags(hints[f.name], namespace, exclude)
            if inner:
                out[f.name] = inner
        elif hasattr(namespace, f.name):
            out[f.name] = getattr(namespace, f.name)
    return out


def replace_nested(obj, changes: dict):
    """``dataclasses.replace`` that descends into nested dataclass fields given as dicts."""
    updates = {}
    for name, value in changes.items():
        current = getattr(obj, name)
        updates[name] = replace_nested(current, value) if isinstance(value, dict) and dataclasses.is_dataclass(current) \
            else value
    return dataclasses.replace(obj, **updates)


def from_flags(cls, namespace: argparse.Namespace, base=None, exclude: typing.Iterable[str] = ()):
    """``base`` (default ``cls()``) with every flag of ``cls`` given on the command line."""
    return replace_nested(cls() if base is None else base, given_flags(cls, namespace, exclude))


def _convert(tp, value):
    tp, optional = _strip_optional(tp)
    if value is None:
        return None
    if dataclasses.is_dataclass(tp) and isinstance(value, dict):
        return from_dict(tp, value)
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin is tuple and isinstance(value, (list, tuple)):
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_convert(args[0], v) for v in value)
        return tuple(_convert(a, v) for a, v in zip(args, value))
    if tp is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def from_dict(cls, data: dict):
    """A ``cls`` from ``dataclasses.asdict`` output, e.g. a JSON config: nested dataclasses
    rebuilt, lists back to tuples; absent keys keep the field's default."""
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"{cls.__name__} has no field {', '.join(unknown)}")
    hints = typing.get_type_hints(cls)
    return cls(**{k: _convert(hints[k], v) for k, v in data.items()})
