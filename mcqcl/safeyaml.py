"""Study files are input from strangers: read them with bounds on everything.

:func:`read_study_text` refuses what is not a regular file (``/dev/zero``, a FIFO), a
file above :data:`MAX_STUDY_BYTES`, text that is not UTF-8 and NUL bytes, before any of
it is parsed. :func:`load_yaml` is PyYAML's safe loader (no Python objects) that also
refuses duplicate keys, nesting deeper than :data:`MAX_DEPTH`, more than
:data:`MAX_ALIASES` aliases, recursive aliases, and documents whose aliases would
expand to more than :data:`MAX_NODES` nodes (an "alias bomb": a few hundred bytes that
unfold into billions of values once anything walks them). Errors are
:class:`~mcqcl.errors.StudyError` naming the file and the line.
"""
from __future__ import annotations

import os
import re
import stat
from pathlib import Path

import yaml
from yaml.nodes import MappingNode, ScalarNode, SequenceNode

from .errors import StudyError, short

MAX_STUDY_BYTES = 1 << 20
"""The largest study file read (1 MiB; the shipped studies are under 5 KiB)."""
MAX_DEPTH = 64
"""The deepest nesting of lists and mappings a study may have."""
MAX_ALIASES = 10_000
"""The most ``*alias`` references in one study."""
MAX_NODES = 100_000
"""The most values a study may hold, as written and once its aliases are expanded (PyYAML
composes ~10^4-10^5 values a second: this bounds the time a study takes to read)."""


def read_study_text(path: str | Path, what: str = "study file") -> str:
    """The text of a study file, refused (StudyError) unless it is a regular file of at
    most :data:`MAX_STUDY_BYTES` bytes of UTF-8 without NUL bytes."""
    path = Path(path)
    try:
        st = os.stat(path)
    except OSError as exc:
        raise StudyError(f"{path}: cannot read the {what} ({exc.strerror})") from None
    if not stat.S_ISREG(st.st_mode):
        kind = "a directory" if stat.S_ISDIR(st.st_mode) else "not a regular file"
        raise StudyError(f"{path}: {kind}; give a YAML {what}")
    if st.st_size > MAX_STUDY_BYTES:
        raise StudyError(f"{path}: {st.st_size} bytes; a {what} may have at most "
                         f"{MAX_STUDY_BYTES} bytes")
    try:
        # O_NONBLOCK: a file replaced by a FIFO after the stat must not hang the open.
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        with os.fdopen(fd, "rb") as fh:
            if not stat.S_ISREG(os.fstat(fh.fileno()).st_mode):
                raise StudyError(f"{path}: not a regular file; give a YAML {what}")
            raw = fh.read(MAX_STUDY_BYTES + 1)
    except OSError as exc:
        raise StudyError(f"{path}: cannot read the {what} ({exc.strerror})") from None
    if len(raw) > MAX_STUDY_BYTES:
        raise StudyError(f"{path}: more than {MAX_STUDY_BYTES} bytes; a {what} may have "
                         f"at most {MAX_STUDY_BYTES} bytes")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[:exc.start].count(b"\n") + 1
        raise StudyError(f"{path}: line {line}: not UTF-8 text (byte 0x{raw[exc.start]:02x} "
                         f"at offset {exc.start}); save the {what} as UTF-8") from None
    if "\0" in text:
        line = text[:text.index("\0")].count("\n") + 1
        raise StudyError(f"{path}: line {line}: a NUL byte; a {what} is text") from None
    return text.removeprefix("\ufeff")


class _BoundedLoader(yaml.SafeLoader):
    """SafeLoader with bounded depth, aliases and expanded size, and no duplicate keys."""

    def __init__(self, stream):
        super().__init__(stream)
        self.depth = 0
        self.aliases = 0
        self.nodes = 0

    def compose_node(self, parent, index):
        self.nodes += 1
        if self.nodes > MAX_NODES:
            mark = self.peek_event().start_mark
            raise StudyError(f"line {mark.line + 1}: more than {MAX_NODES} values")
        if self.check_event(yaml.AliasEvent):
            self.aliases += 1
            if self.aliases > MAX_ALIASES:
                mark = self.peek_event().start_mark
                raise StudyError(f"line {mark.line + 1}: more than {MAX_ALIASES} aliases "
                                 "(*name); write the values out")
            return super().compose_node(parent, index)
        self.depth += 1
        if self.depth > MAX_DEPTH:
            mark = self.peek_event().start_mark
            raise StudyError(f"line {mark.line + 1}: nested more than {MAX_DEPTH} levels "
                             "deep")
        try:
            return super().compose_node(parent, index)
        finally:
            self.depth -= 1

    def construct_mapping(self, node, deep=False):
        if isinstance(node, MappingNode):
            seen = {}
            for key_node, _ in node.value:
                if key_node.tag == "tag:yaml.org,2002:merge":
                    continue
                if isinstance(key_node, ScalarNode):
                    key = self.construct_object(key_node)
                    try:
                        hash(key)
                    except TypeError:
                        continue  # the constructor reports an unhashable key
                    if key in seen:
                        raise StudyError(
                            f"line {key_node.start_mark.line + 1}: duplicate key "
                            f"{short(key)} (first on line {seen[key] + 1}); a key may "
                            "appear once in a mapping")
                    seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep=deep)


# YAML 1.1 (PyYAML) reads 1e-2 and 1E+3 as strings (a float needs a dot there); YAML 1.2
# and every user read them as numbers: targets: [1e-3], n_max: 1e6.
_BoundedLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*[eE][-+]?[0-9]+$"),
    list("-+0123456789"))


def expanded_size(root) -> int:
    """Nodes of a composed document with every alias expanded (a shared node counts
    each time it is referenced); StudyError for a recursive alias, above MAX_NODES, or
    nested deeper than MAX_DEPTH once expanded (aliases can stack depth)."""
    memo: dict[int, tuple[int, int]] = {}   # id -> (expanded nodes, height)
    active: set[int] = set()

    def walk(node, level: int) -> tuple[int, int]:
        key = id(node)
        if key in memo:
            size, height = memo[key]
        elif key in active:
            raise StudyError(f"line {node.start_mark.line + 1}: a recursive alias (a value "
                             "that contains itself)")
        else:
            active.add(key)
            if isinstance(node, SequenceNode):
                children = node.value
            elif isinstance(node, MappingNode):
                children = [x for pair in node.value for x in pair]
            else:
                children = []
            size, height = 1, 1
            for child in children:
                s, h = walk(child, level + 1)
                size, height = size + s, max(height, h + 1)
                if size > MAX_NODES:
                    raise StudyError(f"line {node.start_mark.line + 1}: more than "
                                     f"{MAX_NODES} values once its aliases are expanded "
                                     "(an alias bomb?)")
            active.discard(key)
            memo[key] = (size, height)
        if level + height - 1 > MAX_DEPTH:
            raise StudyError(f"line {node.start_mark.line + 1}: nested more than "
                             f"{MAX_DEPTH} levels deep once its aliases are expanded")
        return size, height

    return walk(root, 1)[0] if root is not None else 0


def _one_line(exc: BaseException, limit: int = 300) -> str:
    """An exception's message on one line, at most ``limit`` characters."""
    text = " ".join(str(exc).replace('in "<unicode string>", ', "").split())
    return text if len(text) <= limit else text[:limit - 1] + "…"


def load_yaml(text: str):
    """Parse one YAML document within the bounds above (StudyError, without the path:
    callers prefix it)."""
    loader = _BoundedLoader(text)
    try:
        node = loader.get_single_node()
        expanded_size(node)  # its recursion stops at MAX_DEPTH levels
        return loader.construct_document(node) if node is not None else None
    except StudyError:
        raise
    except yaml.YAMLError as exc:
        raise StudyError(f"not valid YAML: {_one_line(exc)}") from None
    except (ValueError, OverflowError, TypeError, RecursionError) as exc:
        # PyYAML's constructors: an integer of more than 4300 digits, a bad timestamp
        raise StudyError(f"a value cannot be read: {_one_line(exc)}") from None
    finally:
        loader.dispose()


def load_yaml_file(path: str | Path, what: str = "study file"):
    """:func:`read_study_text` then :func:`load_yaml`; errors prefixed with the path."""
    text = read_study_text(path, what)
    try:
        return load_yaml(text)
    except StudyError as exc:
        raise StudyError(f"{path}: {exc}") from None
