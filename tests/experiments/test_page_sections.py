"""experiments/page_sections.py with experiments.report's results page: a later page rebuilds
the experiments it has runs for and keeps the others from the earlier page as it wrote them
(section, overview row, figures, problems, provenance); a file that is not a results page is
refused by name and overwrites nothing."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from experiments.page_sections import SECTION_TITLES, read_page, split_sections


def _page(root: Path, md: Path, command: str, **kw):
    from experiments.report import build_results

    return build_results(root, md, command, n_resamples=200, **kw)


def test_split_sections_ends_a_section_at_any_heading() -> None:
    text = "\n".join(["# Results", "intro", SECTION_TITLES["first_search"], "", "a", "### sub",
                      "b", "", "## Something else", "c", SECTION_TITLES["gmm_fading"], "d", "",
                      ""])  # fmt: skip
    got = split_sections(text)
    assert got == {"first_search": f"{SECTION_TITLES['first_search']}\n\na\n### sub\nb",
                   "gmm_fading": f"{SECTION_TITLES['gmm_fading']}\nd"}  # fmt: skip


def test_a_later_page_keeps_what_it_has_no_runs_for(results: Path, tmp_path: Path) -> None:
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    shutil.copytree(results / "single", a / "first_search")
    shutil.copytree(results / "learning", a / "dout_vs_dot")
    shutil.copytree(results / "ablation", a / "ablation_weights")
    shutil.rmtree(a / "ablation_weights" / "0")  # a job the sweep asked for left no folder
    page_a = tmp_path / "docs_a" / "results.md"
    res_a = _page(
        a,
        page_a,
        "cmd-a",
        experiments=["first_search", "dout_vs_dot", "ablation_weights", "proposer_ladder"],
    )
    assert "bars_first_search" in res_a.files
    shutil.copytree(results / "learning", b / "dout_vs_dot")
    shutil.copytree(results / "learning", b / "proposer_learning")
    page_b = tmp_path / "docs_b" / "results.md"
    res_b = _page(b, page_b, "cmd-b", keep_from=page_a)

    sec_a, sec_b = split_sections(res_a.markdown), split_sections(res_b.markdown)
    for name in ("first_search", "ablation_weights"):  # kept as written
        assert sec_b[name] == sec_a[name] and f"  - `{name}`: page at" in res_b.markdown
    assert "`dout_vs_dot`: page at" not in res_b.markdown  # it has runs under b: rebuilt
    assert "proposer_learning" in sec_b and "proposer_learning" not in sec_a
    # an experiment the earlier page did not run is not kept: it is "not run" under b
    assert str(b / "proposer_ladder") in {p.path for p in res_b.problems}
    assert "| `proposer_ladder` | (this project: proposer ladder) | 0 |" in res_b.markdown
    # the kept experiment's problem is still one, on the page and in the exit status
    kept = [p for p in res_b.problems if "no job folder" in p.message]
    assert len(kept) == 1 and kept[0].path == "a/ablation_weights"
    assert "| a/ablation_weights | missing |" in res_b.markdown
    # the kept section's figure comes along, byte for byte
    fig = "results/bars_first_search.png"
    assert f"]({fig})" in sec_b["first_search"]
    assert (page_b.parent / fig).read_bytes() == (page_a.parent / fig).read_bytes()
    # a third page from nothing keeps each experiment's first provenance
    res_c = _page(c, tmp_path / "docs_c" / "results.md", "cmd-c", keep_from=page_b)
    got = read_page(tmp_path / "docs_c" / "results.md")
    assert got["first_search"].command == "cmd-a" and got["dout_vs_dot"].command == "cmd-b"
    assert split_sections(res_c.markdown)["first_search"] == sec_a["first_search"]
    assert "proposer_ladder" not in got  # not run anywhere
    # a page of one experiment over an earlier page still covers them all
    res_d = _page(c, tmp_path / "docs_d" / "results.md", "cmd-d", experiments=["gmm_fading"],
                  keep_from=page_b)  # fmt: skip
    assert (
        "| `repeated_search_same` | Table 2 (same task) | 0 | – | – | not run |" in res_d.markdown
    )
    assert split_sections(res_d.markdown)["first_search"] == sec_a["first_search"]


def test_a_file_that_is_not_a_results_page_is_refused(results: Path, tmp_path: Path,
                                                       capsys) -> None:  # fmt: skip
    from experiments.report import main

    bad = tmp_path / "notes.md"
    bad.write_text("# Notes\n\n## Table 1: first-time search\n\nmine\n")
    with pytest.raises(ValueError, match="notes.md: not a results page"):
        read_page(bad)
    root = tmp_path / "root"
    shutil.copytree(results / "single", root / "first_search")
    page = tmp_path / "docs" / "results.md"
    args = ["--paper", str(root), "--results", str(page), "--allow-missing"]
    assert main([*args, "--keep-from", str(bad)]) == 1
    assert "--keep-from" in capsys.readouterr().err and not page.exists()
    assert main([*args, "--keep-from", str(tmp_path / "absent.md")]) == 1
    assert not page.exists()
