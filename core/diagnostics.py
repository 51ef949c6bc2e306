"""Source locations and model errors.

Every diagnostic ptmc reports about a model is a :class:`ModelError` carrying one or more
:class:`Diagnostic` objects, each located by a :class:`Span` in a :class:`SourceFile`.
Rendering follows the compiler convention::

    FILE:LINE:COL: error: MESSAGE
        source line
        ^~~~~

Lines and columns are 1-based.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

from .limits import MAX_HINT_NAME

# Characters that str.splitlines() takes as line ends but lark does not (lark counts only
# '\n'). Inside a quoted source line they are shown as spaces, so the quote stays one line.
_OTHER_LINE_BREAKS = dict.fromkeys(map(ord, "\r\v\f\x1c\x1d\x1e\x85\u2028\u2029"), " ")


@dataclass(frozen=True)
class SourceFile:
    """A model text and the name it is reported under (a path or ``stdlib:NAME``).

    Lines end at ``\n`` only (a ``\r`` before it belongs to the line break), the rule of
    the lexer, so that a line number and the quoted line always agree.
    """

    name: str
    text: str = field(repr=False)

    @cached_property
    def lines(self) -> tuple[str, ...]:
        """The lines of the text, without their line breaks (like ``str.splitlines()`` but
        split at ``\n`` only: a final line break does not start another line)."""
        lines = self.text.split("\n")
        if lines[-1] == "":
            lines.pop()
        return tuple(line[:-1] if line.endswith("\r") else line for line in lines)

    def line(self, number: int) -> str:
        """Line ``number`` (1-based), or ``''`` past the end."""
        return self.lines[number - 1] if 1 <= number <= len(self.lines) else ""


@dataclass(frozen=True)
class Span:
    """A region of a source file: start and end line/column, 1-based, end exclusive."""

    source: SourceFile
    line: int
    col: int
    end_line: int
    end_col: int

    @property
    def location(self) -> str:
        return f"{self.source.name}:{self.line}:{self.col}"

    @property
    def text(self) -> str:
        """The source text of the span (up to the end of its first line)."""
        line = self.source.line(self.line)
        end = self.end_col - 1 if self.end_line == self.line else len(line)
        return line[self.col - 1: end]

    def shifted(self, offset: int, length: int) -> Span:
        """A sub-span on the same line, ``offset`` columns to the right, ``length`` wide."""
        start = self.col + offset
        return Span(self.source, self.line, start, self.line, start + max(length, 1))

    def to(self, other: Span) -> Span:
        """The span from the start of this one to the end of ``other``."""
        return Span(self.source, self.line, self.col, other.end_line, other.end_col)


@dataclass(frozen=True)
class Diagnostic:
    """One located message. ``notes`` are extra located lines (e.g. the first declaration)."""

    span: Span | None
    message: str
    notes: tuple[tuple[Span, str], ...] = ()
    severity: str = "error"

    def render(self) -> str:
        out = [_render_one(self.span, self.severity, self.message)]
        out.extend(_render_one(span, "note", text) for span, text in self.notes)
        return "\n".join(out)


def _render_one(span: Span | None, severity: str, message: str) -> str:
    if span is None:
        return f"ptmc: {severity}: {message}"
    head = f"{span.location}: {severity}: {message}"
    text = span.source.line(span.line).translate(_OTHER_LINE_BREAKS)
    if not text:
        return head
    width = span.end_col - span.col if span.end_line == span.line else len(text) - span.col + 1
    width = max(1, min(width, len(text) - span.col + 1))
    # Keep tabs so that the caret lines up with the source line in a terminal.
    indent = "".join("\t" if ch == "\t" else " " for ch in text[: span.col - 1])
    caret = indent + "^" + "~" * (width - 1)
    return f"{head}\n    {text}\n    {caret}"


def did_you_mean(name: str, candidates) -> str:
    """A ``; did you mean 'x'?`` suffix when a close candidate exists, else ``''``.

    Closeness is the edit distance with transpositions (a swapped pair of letters counts as
    one edit); ties go to the candidate sharing the longer prefix, then to the first in order.
    Names longer than MAX_HINT_NAME characters get no hint (the distance costs the product
    of the lengths).
    """
    if len(name) > MAX_HINT_NAME:
        return ""
    limit = max(1, min(3, len(name) // 3))
    best: tuple[int, int, str] | None = None
    for candidate in candidates:
        if abs(len(candidate) - len(name)) > limit:
            continue  # the distance is at least the difference in length
        distance = _edit_distance(name, candidate)
        if distance > limit or distance >= max(len(name), len(candidate)) or candidate == name:
            continue
        prefix = next((i for i, (a, b) in enumerate(zip(name, candidate, strict=False)) if a != b),
                      min(len(name), len(candidate)))
        key = (distance, -prefix, candidate)
        if best is None or key[:2] < best[:2]:
            best = key
    return f"; did you mean '{best[2]}'?" if best else ""


def _edit_distance(a: str, b: str) -> int:
    """Optimal-string-alignment distance: insertions, deletions, substitutions, swaps."""
    prev2: list[int] = []
    prev = list(range(len(b) + 1))
    for i, ca in enumerate(a, 1):
        row = [i] + [0] * len(b)
        for j, cb in enumerate(b, 1):
            row[j] = min(prev[j] + 1, row[j - 1] + 1, prev[j - 1] + (ca != cb))
            if i > 1 and j > 1 and ca == b[j - 2] and a[i - 2] == cb:
                row[j] = min(row[j], prev2[j - 2] + 1)
        prev2, prev = prev, row
    return prev[-1]
