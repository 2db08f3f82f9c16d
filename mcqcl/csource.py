"""The one way mcqcl writes OpenCL C: a line builder and a parameter buffer.

Generated code (a variant's prelude in :mod:`mcqcl.codegen`, an estimator's strategies
in :mod:`mcqcl.catalog.estimators`, a scene's radiance in :mod:`mcqcl.catalog.scene`) is built with
:class:`CSource`: lines, comments, defines, includes and brace blocks, indented by
nesting. Numbers do not go into that text: :class:`Params` appends them to the kernel's
``__global const double *prm`` buffer and returns the C that reads them, so programs
that differ only in a number are one program (built once; PoCL's cache and the
device's key on the text). Integers that shape the code (dimensions, counts, table
sizes) are written in the source.
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Iterator
from contextlib import contextmanager

INDENT = "    "


def comment_text(text: str) -> str:
    """``text`` safe inside ``/* */`` (a ``*/`` in it would end the comment)."""
    return str(text).replace("*/", "* /")


class CSource:
    """OpenCL C text built a line at a time; ``str(src)`` or :meth:`text` is the text."""

    def __init__(self) -> None:
        self._lines: list[str] = []
        self._depth = 0

    def line(self, *lines: str) -> CSource:
        """Append each argument as one line at the current indentation ("" is blank)."""
        for ln in lines:
            self._lines.append(INDENT * self._depth + ln if ln else "")
        return self

    def lines(self, lines: Iterable[str]) -> CSource:
        return self.line(*lines)

    def snippet(self, text: str) -> CSource:
        """Append ready text (a kernel file, a user expression's helpers) as it is."""
        if text:
            self._lines.append(text.removesuffix("\n"))
        return self

    def comment(self, text: str) -> CSource:
        return self.line(f"/* {comment_text(text)} */")

    def include(self, header: str) -> CSource:
        return self.line(f'#include "{header}"')

    def define(self, name: str, value: object = "") -> CSource:
        return self.line(f"#define {name} {value}".rstrip())

    def undef(self, *names: str) -> CSource:
        return self.line(*(f"#undef {n}" for n in names))

    @contextmanager
    def block(self, head: str | None = None, end: str = "}") -> Iterator[CSource]:
        """``head`` (a signature, a statement) then a braced, indented block."""
        if head is not None:
            self.line(head)
        self.line("{")
        self._depth += 1
        try:
            yield self
        finally:
            self._depth -= 1
            self.line(end)

    def function(self, signature: str, *body: str) -> CSource:
        """A function: ``signature``, then ``body`` lines in braces, then a blank line."""
        with self.block(signature):
            self.line(*body)
        return self.line("")

    def extend(self, other: CSource) -> CSource:
        """Append another builder's lines at this one's indentation."""
        return self.line(*other._lines)

    def text(self) -> str:
        return "\n".join(self._lines) + "\n" if self._lines else ""

    __str__ = text


class Params:
    """The doubles of a kernel's parameter buffer ``prm``, in order.

    :meth:`value` appends a number and returns the C that reads it (``prm[k]``),
    :meth:`table` appends an array and returns a pointer to its first entry
    (``prm + k``). The engine copies :attr:`data` to the buffer the kernel gets."""

    def __init__(self, data: Iterable[float] = (), name: str = "prm") -> None:
        self.data: list[float] = [float(x) for x in data]
        self.name = name

    def value(self, x: float) -> str:
        x = float(x)
        if not math.isfinite(x):
            raise ValueError(f"parameter {x!r} is not finite")
        self.data.append(x)
        return f"{self.name}[{len(self.data) - 1}]"

    def table(self, values: Iterable[float]) -> str:
        off = len(self.data)
        self.data.extend(float(x) for x in values)
        return f"({self.name} + {off})"
