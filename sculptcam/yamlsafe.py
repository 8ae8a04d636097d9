"""Bounded reading of the YAML and JSON files a user hands sculptcam.

Every job, surface, machine file and tool list goes through `load_yaml`, and
every JSON surface file through `load_json`. Both return plain data (mappings,
lists, strings, numbers, booleans, None) and raise one `InputError` naming the
file (and the line, where the parser gives one) for anything they refuse:

- text that is not UTF-8, larger than `MAX_BYTES`, or not valid YAML / JSON;
- a YAML document that expands to more than `MAX_NODES` values. An alias
  (``*a``) stands for the whole subtree its anchor (``&a``) names, so a few kB
  of aliases can expand into a grid of 10⁸ values; every alias counts as the
  values it stands for. (PyYAML's own dumper writes anchors and aliases for
  a list that appears twice, so they are not refused as such.) An alias
  inside the node its anchor names (a recursive structure) is refused;
- lists and mappings nested deeper than `MAX_DEPTH`, aliases expanded (a
  job or surface file needs six levels at most).

The YAML side is PyYAML's safe loader with its composer bounded: the
composer builds the node tree from the parser's events, and here it counts
the values and the depth each event adds, an ``AliasEvent`` as much as its
anchor's node. The events come from libyaml's parser where PyYAML has it
(the chair seat's 48 kB surface file: about 0.07 s, against 0.3 s in the
pure-Python parser); a text libyaml refuses is parsed again by the
pure-Python parser, whose error message names the line.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml
from yaml.composer import Composer, ComposerError
from yaml.constructor import SafeConstructor
from yaml.events import AliasEvent, MappingStartEvent, SequenceStartEvent
from yaml.parser import Parser
from yaml.reader import Reader
from yaml.resolver import Resolver
from yaml.scanner import Scanner

from sculptcam.errors import InputError

#: deepest nesting of lists and mappings a file may have
MAX_DEPTH = 64
#: most values (scalars, lists, mappings) a YAML document may expand to, aliases expanded
MAX_NODES = 1_000_000
#: largest YAML or JSON text read, bytes
MAX_BYTES = 16 * 1024 * 1024


class _Refused(ComposerError):
    """What the bounded composer refuses (too many values, too deep, a recursive alias)."""


class _BoundedComposer(Composer):
    """PyYAML's composer, counting what the document expands to.

    Every node counts once, and an alias counts as the whole subtree it stands
    for, so the count is the number of values the document expands to; nesting
    is counted the same way (an alias adds the depth of its subtree where it
    stands). An alias to a node that is still open (a recursive structure) is
    refused.
    """

    def compose_document(self):
        self._open = 0  # collections open around the node being composed
        self._total = 0  # values the document expands to so far
        self._peak = 0  # deepest expanded nesting reached inside the current node
        self._extent = {}  # anchor → (values, nesting height) of its finished node
        return super().compose_document()

    def _grow(self, count: int, nesting: int, mark) -> None:
        self._total += count
        self._peak = max(self._peak, nesting)
        if nesting > MAX_DEPTH:
            raise _Refused(
                None, None, f"lists and mappings nested deeper than {MAX_DEPTH} levels", mark
            )
        if self._total > MAX_NODES:
            raise _Refused(
                None, None, f"the document expands to more than {MAX_NODES} values "
                "(counting what each alias stands for)", mark,
            )  # fmt: skip

    def compose_node(self, parent, index):
        if self.check_event(AliasEvent):
            event = self.get_event()
            if event.anchor in self.anchors and event.anchor not in self._extent:
                raise _Refused(
                    None, None, f"alias *{event.anchor} inside its own anchor's node "
                    "(a recursive structure)", event.start_mark,
                )  # fmt: skip
            if event.anchor in self._extent:
                count, height = self._extent[event.anchor]
                self._grow(count, self._open + height, event.start_mark)
            return self._alias(event)
        event = self.peek_event()
        collection = isinstance(event, SequenceStartEvent | MappingStartEvent)
        total, peak = self._total, self._peak
        self._peak = self._open
        if collection:
            self._open += 1
        try:
            self._grow(1, self._open, event.start_mark)
            node = super().compose_node(parent, index)
        finally:
            if collection:
                self._open -= 1
        if event.anchor is not None:
            self._extent[event.anchor] = (self._total - total, self._peak - self._open)
        self._peak = max(self._peak, peak)
        return node

    def _alias(self, event):
        """The node an alias stands for (PyYAML's own error for an undefined one)."""
        if event.anchor not in self.anchors:
            raise ComposerError(
                None, None, f"found undefined alias {event.anchor!r}", event.start_mark
            )
        return self.anchors[event.anchor]


class BoundedLoader(Reader, Scanner, Parser, _BoundedComposer, SafeConstructor, Resolver):
    """`yaml.SafeLoader` with the bounded composer (pure Python)."""

    def __init__(self, stream):
        Reader.__init__(self, stream)
        Scanner.__init__(self)
        Parser.__init__(self)
        _BoundedComposer.__init__(self)
        SafeConstructor.__init__(self)
        Resolver.__init__(self)


_CParser = getattr(getattr(yaml, "cyaml", None), "CParser", None)

if _CParser is not None:

    class CBoundedLoader(_CParser, _BoundedComposer, SafeConstructor, Resolver):
        """libyaml's parser, the bounded composer in Python, the safe constructor."""

        def __init__(self, stream):
            _CParser.__init__(self, stream)
            _BoundedComposer.__init__(self)
            SafeConstructor.__init__(self)
            Resolver.__init__(self)

        # the composing methods are the Python composer's, not libyaml's own
        check_node = _BoundedComposer.check_node
        get_node = _BoundedComposer.get_node
        get_single_node = _BoundedComposer.get_single_node

else:  # pragma: no cover - PyYAML without libyaml
    CBoundedLoader = None


def read_text(path) -> str:
    """The UTF-8 text of an input file; InputError naming it when it cannot be read.

    Raises
    ------
    InputError
        When the file is missing or unreadable, larger than `MAX_BYTES`, or
        not UTF-8.
    """
    path = Path(path)
    try:
        size = path.stat().st_size
        if size > MAX_BYTES:
            raise InputError(
                f"file is {size / 2**20:.0f} MiB, more than the {MAX_BYTES // 2**20} MiB "
                "an input file may have",
                path,
            )
        data = path.read_bytes()
    except OSError as exc:
        raise InputError(f"cannot read: {exc.strerror or exc}", path) from exc
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"not UTF-8 text (byte {exc.start})", path) from exc


def _one_line(text) -> str:
    text = " ".join(str(text).split())
    if "integer string conversion" in text:  # Python's own limit, in the user's words
        return "an integer with more than 4300 digits"
    return text


def _yaml_error(exc: yaml.YAMLError, path) -> InputError:
    mark = getattr(exc, "problem_mark", None) or getattr(exc, "context_mark", None)
    where = f"line {mark.line + 1}" if mark is not None else None
    problem = getattr(exc, "problem", None) or str(exc)
    context = getattr(exc, "context", None)
    if context and not context.startswith("while "):  # "expected a single document …"
        problem = f"{context}, {problem}"
    if isinstance(exc, _Refused):
        return InputError(_one_line(problem), path, where)
    return InputError(f"not valid YAML: {_one_line(problem)}", path, where)


def load_yaml(path, text: str | None = None) -> Any:
    """One YAML document as plain data, bounded (module docstring).

    Parameters
    ----------
    path : path-like, the file (read when ``text`` is None; named in errors)
    text : str or None, the file's text when the caller has it

    Raises
    ------
    InputError
        ``FILE: line N: problem`` for a syntax error, an anchor or alias, or
        nesting deeper than `MAX_DEPTH`; ``FILE: problem`` for a value the
        safe constructor cannot build (a date that does not exist, an integer
        of more than 4300 digits) or a file that cannot be read.
    """
    if text is None:
        text = read_text(path)
    loaders = [BoundedLoader] if CBoundedLoader is None else [CBoundedLoader, BoundedLoader]
    for n, loader in enumerate(loaders):
        try:
            return yaml.load(text, Loader=loader)
        except _Refused as exc:
            raise _yaml_error(exc, path) from exc
        except yaml.YAMLError as exc:
            if n + 1 < len(loaders):
                continue  # the pure-Python parser's message names the line
            raise _yaml_error(exc, path) from exc
        except (ValueError, OverflowError) as exc:  # a scalar the constructor cannot build
            raise InputError(f"not valid YAML: {_one_line(exc)}", path) from exc
    raise AssertionError("unreachable")  # pragma: no cover


def load_json(path, text: str | None = None) -> Any:
    """One JSON value as plain data, nested at most `MAX_DEPTH` deep.

    Raises
    ------
    InputError
        ``FILE: line N: not valid JSON: problem``, or ``FILE: problem`` for
        nesting deeper than `MAX_DEPTH` or a file that cannot be read.
    """
    if text is None:
        text = read_text(path)
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"not valid JSON: {exc.msg}", path, f"line {exc.lineno}") from exc
    except RecursionError as exc:
        raise InputError(
            f"not valid JSON: lists and objects nested deeper than {MAX_DEPTH} levels", path
        ) from exc
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise InputError(f"not valid JSON: {_one_line(exc)}", path) from exc
    if depth(data) > MAX_DEPTH:
        raise InputError(
            f"not valid JSON: lists and objects nested deeper than {MAX_DEPTH} levels", path
        )
    return data


def show(value: Any, limit: int = 60) -> str:
    """A value read from a file, for a one-line message: its ``repr`` cut to ``limit``
    characters, a long list or mapping by its size, a huge integer by its length."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10**50:
        return "an integer of more than 50 digits"
    if isinstance(value, list | dict) and len(value) > limit:
        kind = "a list" if isinstance(value, list) else "a mapping"
        return f"{kind} of {len(value)} items"
    try:
        text = repr(value)
    except ValueError:  # an integer too long to print, somewhere inside
        return f"a {type(value).__name__} with an integer too long to print"
    text = " ".join(text.split())
    return text if len(text) <= limit else text[: limit - 1] + "…"


def kind(value: Any) -> str:
    """What sort of value ``value`` is, in words (``a list``, ``nothing (null)``)."""
    if value is None:
        return "nothing (null)"
    names = {dict: "a mapping", list: "a list", str: "a string", bool: "a boolean",
             int: "an integer", float: "a number"}  # fmt: skip
    return names.get(type(value), f"a {type(value).__name__}")


def describe(value: Any) -> str:
    """``kind`` and `show` of a value for a message: ``a list [1, 2]``, ``a string 'x'``,
    ``a list of 20000 items``, ``nothing (null)``."""
    if value is None:
        return kind(value)
    text = show(value)
    return text if text.startswith(("a ", "an ")) else f"{kind(value)} {text}"


def depth(data) -> int:
    """How deep lists and mappings nest in ``data`` (a scalar: 0), without recursion."""
    deepest = 0
    stack = [(data, 1)]
    while stack:
        node, level = stack.pop()
        if isinstance(node, dict):
            children = node.values()
        elif isinstance(node, list):
            children = node
        else:
            continue
        deepest = max(deepest, level)
        stack.extend((child, level + 1) for child in children)
    return deepest
