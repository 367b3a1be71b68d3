r"""Mandatory criteria (host code): parse the Proposer's proposition list and report violations.

The Proposer must answer with exactly one proposition list ``{D4; D5; D6; ...}`` that names each
of the N segments ``D_0..D_(N-1)`` exactly once (paper appendix "Mandatory Criteria": proposition
format, proposition mismatch). Prose around the list is allowed and ignored. Items may be written
``D4`` or ``D_4`` (any case); items are separated by ``;`` (a trailing ``;`` is allowed); LaTeX
braces ``\{ ... \}`` count as braces.

Each violation gets its own feedback message (paper Fig. 3, d1 and d2):

- ``format``: no list, a list that is not ``;``-separated ``D<i>`` items, or an item that is not
  a segment name (anything that "asks for anything else" lands here);
- ``count``: the list does not have N items;
- ``duplicate``: a segment is named more than once;
- ``out_of_range``: an index outside ``0..N-1``;
- ``anomaly``: more than one list, an over-long reply, control characters, an empty reply.

:func:`parse_propositions` never raises and accepts a list only if it is a permutation of
``0..N-1``. Model output is only matched with regular expressions; it is never executed.
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any

FORMAT = "format"
COUNT = "count"
DUPLICATE = "duplicate"
OUT_OF_RANGE = "out_of_range"
ANOMALY = "anomaly"
VIOLATION_KINDS = (FORMAT, COUNT, DUPLICATE, OUT_OF_RANGE, ANOMALY)

_BRACES = re.compile(r"\{([^{}]*)\}")
# D4 | D_4 | D 4, at most 6 digits (longer digit runs are a format error, and this also
# keeps int() away from Python's 4300-digit limit).
_ITEM = re.compile(r"^[dD]\s*_?\s*(\d{1,6})$")
_LOOKS_LIKE_LIST = re.compile(r"[dD]\s*_?\s*\d")
_CONTROL = re.compile(r"[\x00-\x08\x0b\x0c\x0e-\x1f\x7f]")


@dataclasses.dataclass(frozen=True)
class Violation:
    """One mandatory-criteria violation and the feedback message sent to the Proposer."""

    kind: str  # one of VIOLATION_KINDS
    message: str


@dataclasses.dataclass(frozen=True)
class ParseResult:
    """Outcome of the mandatory check of one reply."""

    ok: bool  # True only when ``propositions`` is a permutation of 0..N-1
    propositions: tuple[int, ...] | None  # D, segment indices best first (None unless ok)
    violations: tuple[Violation, ...]
    raw_items: tuple[str, ...] = ()  # the items found in the list, as written

    @property
    def kinds(self) -> tuple[str, ...]:
        return tuple(v.kind for v in self.violations)

    @property
    def feedback(self) -> str:
        """All violation messages, one per line (empty when ok)."""
        return "\n".join(v.message for v in self.violations)

    def to_dict(self) -> dict[str, Any]:
        return {
            "ok": self.ok,
            "propositions": list(self.propositions) if self.propositions else None,
            "violations": [dataclasses.asdict(v) for v in self.violations],
        }


def expected_format(num_segments: int) -> str:
    """The required answer shape, e.g. ``{D5; D4; D6; ...; D10}`` for N = 11."""
    return "{" + "; ".join(f"D{i}" for i in default_order(num_segments)) + "}"


def default_order(num_segments: int) -> tuple[int, ...]:
    """The documented fallback list D: the heading segment first, then outward, left first.

    For N = 11: ``(5, 4, 6, 3, 7, 2, 8, 1, 9, 0, 10)`` (D_0 is at the image's left edge, so lower
    indices are to the robot's left). Used when the Proposer fails; the Evaluator then ranks it.
    """
    c = (num_segments - 1) // 2
    out = [c]
    for k in range(1, num_segments):
        for i in (c - k, c + k):
            if 0 <= i < num_segments and len(out) < num_segments:
                out.append(i)
    return tuple(out)


def parse_propositions(text: object, num_segments: int, max_reply_chars: int = 8000) -> ParseResult:
    """Check a reply against the mandatory criteria. Never raises; see the module docstring."""
    try:
        return _parse(text, num_segments, max_reply_chars)
    except Exception as e:  # defensive: the contract is "never raises"
        return ParseResult(
            False, None, (Violation(ANOMALY, f"The reply could not be read ({e})."),)
        )


def _parse(text: object, n: int, max_reply_chars: int) -> ParseResult:
    fmt = expected_format(n)
    if not isinstance(text, str) or not text.strip():
        return _fail(Violation(ANOMALY, f"The reply was empty. Answer with one list like {fmt}."))
    if len(text) > max_reply_chars:
        return _fail(
            Violation(
                ANOMALY,
                f"The reply was too long ({len(text)} characters, limit {max_reply_chars}). "
                f"Answer briefly and end with one list like {fmt}.",
            )
        )
    if _CONTROL.search(text):
        return _fail(
            Violation(ANOMALY, "The reply contained control characters. Use plain text only.")
        )
    groups = _BRACES.findall(text.replace("\\{", "{").replace("\\}", "}"))
    lists = [g for g in groups if _LOOKS_LIKE_LIST.search(g)]
    if not lists:
        return _fail(
            Violation(
                FORMAT,
                f"No proposition list was found. Give the segments in braces, separated by "
                f"semicolons, best first, exactly like {fmt}.",
            )
        )
    if len(lists) > 1:
        return _fail(
            Violation(
                ANOMALY,
                f"The reply contained {len(lists)} proposition lists. Give exactly one list "
                f"like {fmt}.",
            )
        )
    body = lists[0]
    items = [s.strip() for s in body.split(";")]
    if items and items[-1] == "":
        items = items[:-1]  # a trailing semicolon is tolerated
    violations: list[Violation] = []
    indices: list[int] = []
    bad_items: list[str] = []
    for it in items:
        m = _ITEM.match(it)
        if m is None:
            bad_items.append(it)
        else:
            indices.append(int(m.group(1)))
    if bad_items:
        shown = ", ".join(repr(b[:40]) for b in bad_items[:5])
        hint = " Separate items with ';', not ','." if any("," in b for b in bad_items) else ""
        violations.append(
            Violation(
                FORMAT,
                f"These items are not segment names: {shown}. Each item must be D<i> with "
                f"i in 0..{n - 1}, e.g. {fmt}.{hint}",
            )
        )
    out = sorted({i for i in indices if not 0 <= i < n})
    if out:
        violations.append(
            Violation(
                OUT_OF_RANGE,
                f"Segments {', '.join(f'D{i}' for i in out[:5])} do not exist; only D0..D{n - 1} "
                f"exist.",
            )
        )
    seen: set[int] = set()
    dups: list[int] = []
    for i in indices:
        if i in seen and i not in dups:
            dups.append(i)
        seen.add(i)
    if dups:
        violations.append(
            Violation(
                DUPLICATE,
                f"Segments {', '.join(f'D{i}' for i in dups[:5])} appear more than once; name "
                f"each segment exactly once.",
            )
        )
    if len(items) != n and not bad_items:
        missing = [i for i in range(n) if i not in seen]
        miss_txt = f" Missing: {', '.join(f'D{i}' for i in missing)}." if missing else ""
        violations.append(
            Violation(
                COUNT,
                f"The list has {len(items)} items but there are {n} segments; name all {n} "
                f"exactly once.{miss_txt}",
            )
        )
    elif not violations and sorted(indices) != list(range(n)):
        # Unreachable given the checks above; kept so an invalid list is never accepted.
        violations.append(Violation(COUNT, f"The list must name D0..D{n - 1} exactly once."))
    if violations:
        return ParseResult(False, None, tuple(violations), tuple(items))
    return ParseResult(True, tuple(indices), (), tuple(items))


def _fail(v: Violation) -> ParseResult:
    return ParseResult(False, None, (v,))


def format_propositions(propositions: tuple[int, ...] | list[int]) -> str:
    """``(4, 5, 3)`` -> ``{D4; D5; D3}``."""
    return "{" + "; ".join(f"D{int(i)}" for i in propositions) + "}"
