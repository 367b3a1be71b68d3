"""The results page's parts per experiment, and what an earlier page keeps.

The machines the experiments run on need not keep their runs between sittings; the committed
page does. ``experiments.report --paper ROOT --keep-from docs/results.md`` rebuilds the
experiments that have runs under ``ROOT`` and keeps the others from the earlier page as it wrote
them: the experiment's row of the overview, its section (from its ``## `` title to the next
``## ``) and its rows of "Missing / partial", each with the commit and command of the page that
made it. An experiment the earlier page lists as "not run" is not kept.

    kept = read_page(Path("docs/results.md"))     # experiment -> KeptExperiment
    sections = split_sections(markdown)           # experiment -> its section's text
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

__all__ = ["MISSING_TITLE", "SECTION_TITLES", "KeptExperiment", "experiment_of", "read_page",
           "split_sections"]  # fmt: skip

# experiment -> the title of its section on the results page (its one place)
SECTION_TITLES = {
    "first_search": "## Table 1: first-time search",
    "first_search_heldout": "## Table 1 on held-out seeds (100-129)",
    "repeated_search_same": "## Table 2: repeated search, same task (episodes k >= 1)",
    "repeated_search_changed": "## Table 2: repeated search, changed task (episodes k >= 1)",
    "module_timing": "## Table 3: time per module",
    "dout_vs_dot": "## DoUT vs DoT: model calls per reasoning cycle (paper Fig. 4)",
    "proposer_learning": "## Proposer learning curves (paper Fig. 6)",
    "ablation_weights": "## Ablation of the Evaluator weights (this project)",
    "gmm_fading": "## Task-map fading (this project)",
    "proposer_ladder": "## Proposer ladder (this project)",
    "ablation_additions": "## GET's additions (this project)",
}
MISSING_TITLE = "## Missing / partial"
KEPT_HEADER = (
    "- Kept from earlier pages (no runs of theirs under the runs' root; rerun to replace):"
)
_KEPT_LINE = re.compile(r"^  - `(?P<name>[\w-]+)`: page at `(?P<commit>[^`]*)`, "
                        r"command `(?P<command>.*)`$")  # fmt: skip
_NOT_RUN = "not run"


@dataclass(frozen=True)
class KeptExperiment:
    """One experiment as an earlier page showed it."""

    name: str
    overview_row: str  # its row of the overview table, as written
    section: str  # its section, title included, as written (no trailing blank lines)
    problems: tuple[tuple[str, str, str], ...]  # its "Missing / partial" rows: path, kind, message
    page_commit: str  # the commit of the page that made the section
    command: str  # that page's command

    def kept_line(self) -> str:
        """Its line under :data:`KEPT_HEADER` (the provenance a later page keeps)."""
        return f"  - `{self.name}`: page at `{self.page_commit}`, command `{self.command}`"


def _cells(row: str) -> list[str]:
    """A Markdown table row's cells, with ``\\|`` (an escaped bar) unescaped."""
    inner = row.strip()[1:-1]
    return [c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", inner)]


def split_sections(markdown: str) -> dict[str, str]:
    """The page's section per experiment: from its title in :data:`SECTION_TITLES` up to the
    next ``## `` heading, trailing blank lines dropped. Headings of no experiment end the
    section before them and belong to none."""
    by_title = {t: n for n, t in SECTION_TITLES.items()}
    out: dict[str, list[str]] = {}
    current: list[str] | None = None
    for line in markdown.splitlines():
        if line.startswith("## "):
            name = by_title.get(line.rstrip())
            current = out.setdefault(name, []) if name else None
        if current is not None:
            current.append(line)
    return {n: "\n".join(ls).rstrip("\n") for n, ls in out.items()}


def experiment_of(path: str) -> str | None:
    """The experiment a "Missing / partial" path belongs to: its first part that names one."""
    return next((p for p in Path(path).parts if p in SECTION_TITLES), None)


def read_page(path: str | Path) -> dict[str, KeptExperiment]:
    """What the results page at ``path`` keeps: every experiment with a section and an overview
    row whose status is not "not run". Raises ``ValueError`` naming the page when it is not a
    results page (no ``- Commit:`` line or no overview rows)."""
    path = Path(path)
    text = path.read_text()
    head = text.split("\n## ", 1)[0].splitlines()
    commit = next((m.group(1) for x in head if (m := re.match(r"^- Commit: `([^`]*)`$", x))),
                  None)  # fmt: skip
    command = next((m.group(1) for x in head if (m := re.match(r"^- Command: `(.*)`$", x))), "")
    if commit is None:
        raise ValueError(f"{path}: not a results page (no '- Commit:' line)")
    earlier = {m["name"]: (m["commit"], m["command"]) for x in head
               if (m := _KEPT_LINE.match(x))}  # fmt: skip
    rows = {}
    for x in head:
        m = re.match(r"^\| `([\w-]+)` \|", x)
        if m and m.group(1) in SECTION_TITLES:
            rows[m.group(1)] = x
    if not rows:
        raise ValueError(f"{path}: not a results page (no overview rows)")
    problems: dict[str, list[tuple[str, str, str]]] = {}
    if MISSING_TITLE in text:
        for x in text.split(MISSING_TITLE, 1)[1].split("\n## ", 1)[0].splitlines():
            if not x.startswith("|") or x.startswith("|---") or x.startswith("| Path |"):
                continue
            cells = _cells(x)
            name = experiment_of(cells[0]) if len(cells) == 3 else None
            if name:
                problems.setdefault(name, []).append((cells[0], cells[1], cells[2]))
    sections = split_sections(text)
    kept = {}
    for name, row in rows.items():
        if _cells(row)[-1] == _NOT_RUN or name not in sections:
            continue
        page_commit, cmd = earlier.get(name, (commit, command))
        kept[name] = KeptExperiment(name, row, sections[name], tuple(problems.get(name, ())),
                                    page_commit, cmd)  # fmt: skip
    return kept
