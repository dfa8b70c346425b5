"""YAML helpers shared by the env configs and the agents' configs.

:func:`load` is the one way the package reads a YAML text a user gave it: ``yaml.safe_load``
(no tags that build Python objects) after three checks on the composed node graph, each a
:class:`YamlError` (a ``ValueError``) with the line(s):

* the text is at most :data:`MAX_BYTES` long;
* a mapping repeats no key (PyYAML silently keeps the last one);
* the document, aliases expanded, has at most :data:`MAX_NODES` nodes (a "billion laughs"
  file of a few hundred bytes otherwise expands to millions of nodes);
* no collection is nested deeper than :data:`MAX_DEPTH` levels (PyYAML composes nested
  collections recursively, so a few kB of ``[[[[...`` would end in a RecursionError).

:func:`read_yaml_file` reads a file that way (size limit, UTF-8 check) into a :class:`YamlDoc`,
whose ``where(*keys)`` gives the ``file:line`` of a key for error messages.
"""

from __future__ import annotations

import os
import stat
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

__all__ = ["MAX_BYTES", "MAX_NODES", "MAX_DEPTH", "YamlError", "ConfigFileError", "read_text", "YamlFileError",
           "YamlDoc",
           "key_lines", "line_of", "load", "read_yaml_file"]

#: largest YAML text accepted [characters] (configs are a few kB)
MAX_BYTES = 1_000_000
#: most nodes of a document with its aliases expanded
MAX_NODES = 100_000
#: deepest nesting of collections accepted (configs nest a few levels; Python's recursion limit,
#: which PyYAML's composer and constructor run into, is about 1000 frames)
MAX_DEPTH = 100


class YamlError(ValueError):
    """A YAML text that is malformed, too large, expands too far or repeats a key.
    ``line``: the 1-based line (None when not one line); ``detail``: the message without it."""

    def __init__(self, detail: str, line: int | None = None, syntax: bool = False) -> None:
        super().__init__(f"line {line}: {detail}" if line else detail)
        self.detail, self.line, self.syntax = detail, line, syntax


class ConfigFileError(ValueError):
    """A config file that cannot be read as a YAML text; the message names the file."""


def read_text(path: str | os.PathLike) -> str:
    """The text of the config file ``path``: a regular file (not a device, pipe or folder),
    UTF-8, at most :data:`MAX_BYTES` bytes, else :class:`ConfigFileError` ``"config file 'PATH':
    ..."`` saying why. At most ``MAX_BYTES + 1`` bytes are ever read, whatever ``stat`` says (a
    device such as ``/dev/zero`` reports size 0 and never ends)."""
    name = os.fspath(path)
    try:
        with open(name, "rb") as f:
            if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
                raise ConfigFileError(f"config file {name!r}: not a regular file; expected a YAML file")
            data = f.read(MAX_BYTES + 1)
    except OSError as exc:
        raise ConfigFileError(f"config file {name!r}: cannot be read ({exc.strerror})") from None
    if len(data) > MAX_BYTES:
        raise ConfigFileError(f"config file {name!r}: more than {MAX_BYTES} bytes; YAML configs "
                              f"are limited to {MAX_BYTES}")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigFileError(f"config file {name!r}: not a UTF-8 text file (byte {exc.start}: "
                              f"{exc.reason}); expected YAML") from None


def _syntax_error(exc: yaml.YAMLError) -> YamlError:
    """PyYAML's parse error as a YamlError (``syntax=True``: the text is not YAML)."""
    mark = getattr(exc, "problem_mark", None)
    return YamlError(str(getattr(exc, "problem", None) or exc),
                     mark.line + 1 if mark is not None else None, syntax=True)


def _too_deep(line: int | None) -> YamlError:
    return YamlError(f"nested deeper than {MAX_DEPTH} levels", line)


class _DepthLimitedLoader(yaml.SafeLoader):
    """SafeLoader whose (recursive) composer stops at :data:`MAX_DEPTH` nested nodes, before
    Python's recursion limit does."""

    def compose_node(self, parent, index):
        self._depth = getattr(self, "_depth", 0) + 1
        try:
            if self._depth > MAX_DEPTH:
                raise _too_deep(self.peek_event().start_mark.line + 1)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


def _compose(text: str):
    if len(text) > MAX_BYTES:
        raise YamlError(f"the file is {len(text)} characters long; YAML configs are limited to "
                        f"{MAX_BYTES}")
    try:
        return yaml.compose(text, Loader=_DepthLimitedLoader)
    except yaml.YAMLError as exc:
        raise _syntax_error(exc) from None


def _walk(root, visit=None) -> None:
    """Visit every (key path, node) of the composed graph, aliases expanded, counting nodes
    (:data:`MAX_NODES`), checking the nesting depth (:data:`MAX_DEPTH`; aliases can nest an
    anchored collection deeper than the text does) and rejecting repeated mapping keys."""
    count = 0
    stack = [((), root)]
    while stack:
        path, node = stack.pop()
        count += 1
        if count > MAX_NODES:
            raise YamlError(f"the document expands (aliases included) to more than {MAX_NODES} "
                            f"nodes; anchors and aliases (&a / *a) may not multiply it like this")
        if len(path) > MAX_DEPTH:
            raise _too_deep(node.start_mark.line + 1)
        if isinstance(node, yaml.MappingNode):
            seen: dict = {}
            for k, v in node.value:
                if isinstance(k, yaml.ScalarNode) and k.tag != "tag:yaml.org,2002:merge":
                    key = (k.tag, k.value)
                    if key in seen:
                        raise YamlError(f"duplicate key {k.value!r} at lines {seen[key]} and "
                                        f"{k.start_mark.line + 1}", k.start_mark.line + 1)
                    seen[key] = k.start_mark.line + 1
                p = path + (k.value,)
                if visit is not None:
                    visit(p, k.start_mark.line + 1)
                stack.append((p, v))
        elif isinstance(node, yaml.SequenceNode):
            for i, v in enumerate(node.value):
                p = path + (i,)
                if visit is not None:
                    visit(p, v.start_mark.line + 1)
                stack.append((p, v))


def load(text: str) -> tuple[Any, dict]:
    """``(data, key_lines)`` of a YAML text, checked as the module docstring says."""
    root = _compose(text)
    lines: dict = {}
    if root is not None:
        _walk(root, lines.setdefault)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:   # composed fine, but a value cannot be constructed
        raise _syntax_error(exc) from None
    return data, lines


def key_lines(text: str) -> dict:
    """{key path tuple: 1-based line} for every mapping key and sequence item of a YAML text
    ({} for a text :func:`load` rejects)."""
    try:
        return load(text)[1]
    except YamlError:
        return {}


def line_of(lines: dict, path: tuple) -> int | None:
    """The line of the key path ``path`` in a :func:`load` line map, or of its nearest parent
    that has one (None when none has)."""
    while path and path not in lines:
        path = path[:-1]
    return lines.get(path)


class YamlFileError(YamlError):
    """A YAML file that cannot be read, is too large, is not UTF-8 text, is malformed or (with
    ``mapping=True``) is not a mapping; ``str(exc)`` is the one-line message naming the file (and
    the line), ``path`` the file."""

    def __init__(self, message: str, path: Path, line: int | None = None, syntax: bool = False) -> None:
        super().__init__(message, line, syntax)
        self.args = (message,)
        self.path = path


@dataclass
class YamlDoc:
    """A YAML file read by :func:`read_yaml_file`: its ``data`` and the key path -> line map."""

    path: Path
    data: Any
    lines: dict = field(default_factory=dict)

    def where(self, *keys) -> str:
        """``'file:line'`` of the key path ``keys`` (or of its nearest parent with a line), else
        ``'file'``."""
        line = line_of(self.lines, tuple(str(k) for k in keys))
        return f"{self.path}:{line}" if line else str(self.path)


def read_yaml_file(path: str | os.PathLike, *, mapping: bool = False) -> YamlDoc:
    """Read a YAML file with the checks of :func:`load` (at most :data:`MAX_BYTES`, UTF-8 text);
    ``mapping``: the top level must be a mapping (an empty file is ``{}``).  Every problem is a
    :class:`YamlFileError`."""
    p = Path(path)
    try:
        text = read_text(p)
    except ConfigFileError as exc:
        raise YamlFileError(str(exc), p) from None
    try:
        data, lines = load(text)
    except YamlError as exc:
        raise YamlFileError(f"{p}{f':{exc.line}' if exc.line else ''}: "
                            f"{'malformed YAML: ' if exc.syntax else ''}{exc.detail}", p, exc.line,
                            exc.syntax) from None
    if mapping:
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise YamlFileError(f"{p}:1: expected a mapping at the top level, found "
                                f"{type(data).__name__}", p, 1)
    return YamlDoc(p, data, lines)
