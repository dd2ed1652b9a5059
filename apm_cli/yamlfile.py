"""Reading small YAML files safely (case files, GA profiles, scenario files, ...).

A low-level module (it imports only yaml and errors) so that config, ga.settings and
scenarios can all read YAML without importing each other.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from .errors import InputError

MAX_YAML_BYTES = 1 << 20  # a case or profile is a few KB; anything larger is not one
MAX_YAML_DEPTH = 32  # nesting levels; a case needs 4
_MAX_PROBLEM_CHARS = 200  # the parser's own text, quoted in our one-line message


class _Refused(Exception):
    """A YAML construct we do not accept; the message says what and where."""


class _StrictLoader(yaml.SafeLoader):
    """``yaml.SafeLoader`` without aliases/anchors (no "billion laughs", no
    expansion into huge values), with a nesting limit and duplicate keys refused
    (PyYAML silently keeps the last one)."""

    def compose_node(self, parent, index):
        event = self.peek_event()
        line = event.start_mark.line + 1
        if isinstance(event, yaml.AliasEvent):
            raise _Refused(f"line {line}: alias *{event.anchor[:40]} is not accepted; "
                           "write the value out instead of referring to an anchor")
        if getattr(event, "anchor", None) is not None:
            raise _Refused(f"line {line}: anchor &{event.anchor[:40]} is not accepted; "
                           "write every value out (no anchors or aliases)")
        self._depth = getattr(self, "_depth", 0) + 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                raise _Refused(f"line {line}: nested more than {MAX_YAML_DEPTH} levels deep")
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        seen: dict = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.setdefault(key, key_node.start_mark.line + 1)
            except TypeError:  # an unhashable key: PyYAML reports it below
                continue
            if first != key_node.start_mark.line + 1:
                raise _Refused(f"line {key_node.start_mark.line + 1}: duplicate key "
                               f"{str(key)[:60]!r} (first at line {first}); keep one")
        return super().construct_mapping(node, deep)

    def construct_yaml_int(self, node):
        # a case value has a few digits; a huge one breaks float() or int() later
        if len(node.value) > MAX_YAML_INT_CHARS:
            raise _Refused(f"line {node.start_mark.line + 1}: an integer of {len(node.value)} "
                           f"characters; no value here needs more than {MAX_YAML_INT_CHARS}")
        return super().construct_yaml_int(node)


MAX_YAML_INT_CHARS = 30
_StrictLoader.add_constructor("tag:yaml.org,2002:int", _StrictLoader.construct_yaml_int)


def _one_line(text: str) -> str:
    text = " ".join(str(text).split())
    if len(text) > _MAX_PROBLEM_CHARS:
        text = text[:_MAX_PROBLEM_CHARS] + "..."
    return text


def load_yaml(path: str | Path, what: str = "YAML file") -> Any:
    """Parse a small YAML file safely (None for an empty file); ``what`` names the file
    in the messages ("config file", "GA profile"). Not found, larger than
    ``MAX_YAML_BYTES``, not UTF-8, not YAML, an anchor or alias, a duplicate key, or
    nested deeper than ``MAX_YAML_DEPTH``: one InputError line naming the file (and
    the line)."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            data = fh.read(MAX_YAML_BYTES + 1)
    except FileNotFoundError:
        raise InputError(f"{path}: {what} not found") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder; give the path of a {what}") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read {what}: {exc.strerror}") from None
    if len(data) > MAX_YAML_BYTES:
        raise InputError(f"{path}: larger than {MAX_YAML_BYTES // 1024} KiB; a {what} is a "
                         "few KB of YAML (is this the right file?)")
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not UTF-8 text (byte {exc.start + 1} is "
                         f"0x{data[exc.start]:02x}); save the {what} as UTF-8") from None
    try:
        return yaml.load(text, Loader=_StrictLoader)  # noqa: S506 - a SafeLoader subclass
    except _Refused as exc:
        raise InputError(f"{path}: {exc}") from None
    except yaml.MarkedYAMLError as exc:
        parts = []
        for text, mark in ((exc.problem, exc.problem_mark), (exc.context, exc.context_mark)):
            if text:
                at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
                parts.append(f"{_one_line(text)}{at}")
        problem = " (".join(parts) + (")" if len(parts) > 1 else "")
        raise InputError(f"{path}: not valid YAML: {problem or type(exc).__name__}") from None
    except (yaml.YAMLError, RecursionError) as exc:
        raise InputError(f"{path}: not valid YAML: {_one_line(exc)}") from None
