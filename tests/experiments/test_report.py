"""experiments/report.py on small real results (tests/experiments/conftest.py): the tables'
numbers against a direct computation from the JSONL files, missing / partial runs reported, bad
files named, the command line."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from experiments.report import TIMING_KEYS, TIMING_SKIP, build_report

ROOT = Path(__file__).resolve().parents[2]


def _episodes(folder: Path) -> list[dict]:
    return [json.loads(x) for x in (folder / "episodes.jsonl").read_text().splitlines()]


def _row(rows: list[dict], **match) -> dict:
    (row,) = [r for r in rows if all(r[k] == v for k, v in match.items())]
    return row


def _check(row: dict, eps: list[dict], prefix: str = "") -> None:
    path = np.array([e["path_length_m"] for e in eps])
    time = np.array([e["time_s"] for e in eps])
    assert row[f"{prefix}episodes"] == len(eps) > 0
    assert row[f"{prefix}path_length_avg_m"] == pytest.approx(path.mean())
    assert row[f"{prefix}path_length_std_m"] == pytest.approx(path.std())
    assert row[f"{prefix}time_avg_s"] == pytest.approx(time.mean())
    assert row[f"{prefix}time_std_s"] == pytest.approx(time.std())
    assert row[f"{prefix}success_rate"] == pytest.approx(np.mean([e["success"] for e in eps]))


def _copy(results: Path, tmp_path: Path) -> Path:
    dst = tmp_path / "results"
    shutil.copytree(results, dst)
    return dst


def test_tables_match_a_direct_computation_from_the_jsonl(results: Path, tmp_path: Path) -> None:
    rep = build_report([results], tmp_path / "out")
    assert not rep.problems, rep.problems
    t1 = rep.tables["table1_first_search"]
    get_same = _episodes(results / "single" / "get_same")
    fn = _episodes(results / "single" / "fn_changed")
    assert len(get_same) == len(fn) == 2
    # Table 1: episode index 0 only, per method; the sweep's jobs are their own variants.
    _check(_row(t1, method="get", variant=""), [e for e in get_same if e["episode"] == 0])
    _check(_row(t1, method="frontier_nearest", variant=""), [fn[0]])
    for job, w in (("0", "0"), ("1", "1.5")):
        row = _row(t1, method="get", variant=f"evaluator.w_turn={w}")
        _check(row, _episodes(results / "ablation" / job))
        assert row["spl"] == pytest.approx(_episodes(results / "ablation" / job)[0]["spl"])
    assert {r["status"] for r in t1} == {"ok"}
    # Table 2: index >= 1, same task (GET) and changed task (frontier_nearest, run.change_task).
    t2 = rep.tables["table2_repeated_search"]
    assert {(r["method"], r["variant"]) for r in t2} == {("get", ""), ("frontier_nearest", "")}
    _check(_row(t2, method="get"), [get_same[1]], "same_")
    assert _row(t2, method="get")["changed_episodes"] == 0
    _check(_row(t2, method="frontier_nearest"), [fn[1]], "changed_")
    assert _row(t2, method="frontier_nearest")["status"].startswith("partial: no same-task")
    # Table 3: each module's mean over the decisions that timed it, its first TIMING_SKIP values
    # in the run left out (compilation) except the model's.
    t3 = rep.tables["table3_module_timing"]
    folder = results / "single" / "get_same"
    decs = [
        json.loads(x)["wall_ms"]
        for k in (0, 1)
        for x in (folder / f"decisions_0_{k}.jsonl").read_text().splitlines()
    ]
    row = _row(t3, method="get", variant="")
    assert row["decisions"] == len(decs) == sum(e["decisions"] for e in get_same)
    compiled = []
    for key in TIMING_KEYS:
        every = [d[key] for d in decs if key in d]
        vals = every if key == "model_ms" else every[TIMING_SKIP:]
        if vals:
            assert row[key] == pytest.approx(np.mean(vals)), key
        elif every:  # too few to leave any out: all of them, and the status says so
            assert row[key] == pytest.approx(np.mean(every)), key
            compiled.append(TIMING_KEYS[key])
        else:
            assert row[key] is None, key
    # the map step is timed whole, or stage by stage (search.map.time_stages: module_timing)
    assert row["map_step_ms"] is not None or row["label_points_ms"] is not None
    assert row["model_ms"] is not None
    assert row["evaluator_ms"] is not None  # timed by every DoUT decision: never "–"
    if compiled:
        assert row["status"].startswith("partial: ") and compiled[0] in row["status"]
    else:
        assert row["status"] == "ok"
    # The CSV holds the same numbers; the Markdown shows them.
    with (tmp_path / "out" / "table1_first_search.csv").open() as f:
        csv_rows = list(csv.DictReader(f))
    assert len(csv_rows) == len(t1) and "status" in csv_rows[0]
    got = {(r["method"], r["variant"]): float(r["path_length_avg_m"]) for r in csv_rows}
    assert got == pytest.approx({(r["method"], r["variant"]): r["path_length_avg_m"] for r in t1})
    md = (tmp_path / "out" / "report.md").read_text()
    assert f"{_row(t1, method='get', variant='')['path_length_avg_m']:.2f}" in md
    assert "Nothing missing" in md


def test_ablation_learning_tables_and_plots(results: Path, tmp_path: Path) -> None:
    rep = build_report([results / "ablation", results / "learning"], tmp_path / "out")
    ab = rep.tables["ablation"]
    assert [r["setting"] for r in ab] == ["evaluator.w_turn=0", "evaluator.w_turn=1.5"]
    for r, job in zip(ab, ("0", "1"), strict=True):
        _check(r, _episodes(results / "ablation" / job))
    learn = rep.tables["learning"]
    summary = json.loads((results / "learning" / "summary.json").read_text())
    on = _row(learn, variant="learning_on")
    assert on["tau_last_fifth"] == summary["curves"]["learning_on"]["tau_last_fifth"]
    assert on["tasks_to_convergence"] == summary["tasks_to_convergence"]["dout_learning_on"]
    for name in ("bars_first_search", "ablation_heatmap", "learning_curves", "calls_per_task"):
        assert rep.files[name].read_bytes()[:4] == b"\x89PNG", name
    assert not list((tmp_path / "out").glob(".*.tmp"))  # atomic writes left no temporaries


def test_rescore_table_and_plot(results: Path, tmp_path: Path) -> None:
    rep = build_report([results / "rescore"], tmp_path / "out")
    assert not rep.problems, rep.problems
    meta = json.loads((results / "rescore" / "rescore.json").read_text())
    rows = rep.tables["rescore"]
    assert [r["kind"] for r in rows[:5]] == [n["kind"] for n in meta["named"]]
    paper = rows[0]
    assert (paper["w_order"], paper["w_safety"], paper["w_revisit"], paper["w_turn"]) == (
        2.5, 10.0, 3.0, 1.5,
    )  # fmt: skip
    assert paper["changed_vs_reference"] == meta["named"][0]["changed_vs_reference"]
    mean = _row(rows, kind="mean over all weights")
    with (results / "rescore" / "rescore.csv").open() as f:
        changed = [float(r["changed_vs_reference"]) for r in csv.DictReader(f)]
    assert len(changed) == 200 and mean["changed_vs_reference"] == pytest.approx(np.mean(changed))
    assert rep.files["rescore_weights"].read_bytes()[:4] == b"\x89PNG"
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "rescore.json").write_text(json.dumps({"format_version": 99}))
    rep = build_report([tmp_path / "bad"], tmp_path / "out2")
    (prob,) = rep.problems
    assert prob.path == str(tmp_path / "bad" / "rescore.json") and "format_version" in prob.message


def test_learning_multirun_keeps_the_swept_profile(results: Path, tmp_path: Path) -> None:
    sweep = tmp_path / "proposer_learning"
    for i, noise in enumerate(("0.05", "0.3")):  # a dout_learning multirun's layout
        job = sweep / str(i)
        shutil.copytree(results / "learning", job)
        (job / ".hydra").mkdir()
        (job / ".hydra" / "overrides.yaml").write_text(
            f"- +experiment=proposer_learning\n- proposer.score_noise={noise}\n"
        )
    (sweep / "multirun.yaml").write_text(
        "hydra:\n  sweeper:\n    params:\n      proposer.score_noise: 0.05,0.3\n"
        "  overrides:\n    task: [+experiment=proposer_learning]\n"
    )
    rep = build_report([sweep], tmp_path / "out")
    assert not rep.problems and not rep.runs, rep.problems
    settings = {(r["setting"], r["variant"]) for r in rep.tables["learning"]}
    assert settings == {
        (f"proposer.score_noise={n}", v) for n in ("0.05", "0.3")
        for v in ("learning_on", "learning_off")
    }  # fmt: skip
    assert "proposer.score_noise=0.3" in rep.markdown
    shutil.rmtree(sweep / "1")
    rep = build_report([sweep], tmp_path / "out")
    (prob,) = rep.problems
    assert prob.kind == "missing" and "proposer.score_noise=0.3: no job folder" in prob.message


def test_missing_and_partial_runs_are_reported(results: Path, tmp_path: Path) -> None:
    res = _copy(results, tmp_path)
    job1 = res / "ablation" / "1"
    for p in job1.iterdir():  # the job ran but left no results
        if p.is_file():
            p.unlink()
    shutil.rmtree(res / "ablation" / "0")  # the sweep asked for it; no folder at all
    lines = (res / "single" / "get_same" / "episodes.jsonl").read_text().splitlines()
    (res / "single" / "get_same" / "episodes.jsonl").write_text(lines[0] + "\n")
    (res / "single" / "fn_changed" / "summary.json").unlink()  # unfinished run
    crashed = res / "single" / "crashed"  # a Hydra run of the search job that wrote nothing
    (crashed / ".hydra").mkdir(parents=True)
    shutil.copy(res / "ablation" / "1" / ".hydra" / "config.yaml", crashed / ".hydra")
    rep = build_report([res], tmp_path / "out")
    probs = {(p.kind, p.path): p.message for p in rep.problems}
    assert "no episodes.jsonl" in probs[("missing", str(job1.resolve()))]
    assert "evaluator.w_turn=0" in probs[("missing", str((res / "ablation").resolve()))]
    get_same = str((res / "single" / "get_same").resolve())
    assert "1 readable records, summary.json says 2" in probs[("partial", get_same)]
    fn = str((res / "single" / "fn_changed").resolve())
    assert "did not finish" in probs[("partial", fn)]
    assert "no episodes.jsonl" in probs[("missing", str(crashed.resolve()))]
    ab = {r["setting"]: r for r in rep.tables["ablation"]}
    assert ab["evaluator.w_turn=1.5"]["status"].startswith("missing")
    assert ab["evaluator.w_turn=0"]["status"] == "missing: no episodes (no job folder)"
    t1 = rep.tables["table1_first_search"]
    assert _row(t1, method="get", variant="")["status"].startswith("partial")
    assert _row(t1, variant="evaluator.w_turn=1.5")["episodes"] == 0
    md = rep.markdown.split("## Missing / partial")[1]
    assert str(job1.resolve()) in md and "no job folder" in md
    text = (tmp_path / "out" / "problems.csv").read_text()
    assert "no job folder" in text and "did not finish" in text


def test_a_method_scene_cell_without_data_is_a_row_that_says_so(results: Path, tmp_path: Path):
    res = _copy(results, tmp_path)
    fn = res / "single" / "fn_changed"
    for name in ("episodes.jsonl", "summary.json"):  # pretend this run was in the campus
        (fn / name).write_text((fn / name).read_text().replace('"small"', '"campus"'))
    rep = build_report([res / "single"], tmp_path / "out")
    t1 = rep.tables["table1_first_search"]
    assert {(r["scene"], r["method"]) for r in t1} == {
        (s, m) for s in ("campus", "small") for m in ("get", "frontier_nearest")
    }
    empty = _row(t1, scene="campus", method="get")
    assert empty["episodes"] == 0 and empty["path_length_avg_m"] is None
    assert empty["status"] == "missing: no first-time episodes"
    assert any(p.kind == "no data" and p.path == "campus/get" for p in rep.problems)


def test_a_sweep_over_one_scene_has_no_cells_in_the_scenes_of_another(
    results: Path, tmp_path: Path
) -> None:
    """The single runs span two scenes, the weight sweep one: the sweep's variants get rows in
    its own scene only, and no "no data" problem for the other (the results page pools every
    experiment's runs into these tables)."""
    res = _copy(results, tmp_path)
    fn = res / "single" / "fn_changed"
    for name in ("episodes.jsonl", "summary.json"):  # this single run was in the campus
        (fn / name).write_text((fn / name).read_text().replace('"small"', '"campus"'))
    rep = build_report([res / "single", res / "ablation"], tmp_path / "out")
    t1 = rep.tables["table1_first_search"]
    swept = {(r["scene"], r["variant"]) for r in t1 if r["variant"]}
    assert swept == {("small", "evaluator.w_turn=0"), ("small", "evaluator.w_turn=1.5")}
    assert {(r["scene"], r["method"]) for r in t1 if not r["variant"]} == {
        (s, m) for s in ("campus", "small") for m in ("get", "frontier_nearest")
    }  # the single runs keep their cross product
    no_data = {p.path for p in rep.problems if p.kind == "no data"}
    assert "campus/get" in no_data and not [p for p in no_data if "w_turn" in p], no_data


def test_bad_files_are_named_and_the_rest_still_builds(results: Path, tmp_path: Path) -> None:
    res = _copy(results, tmp_path)
    bad_summary = res / "single" / "get_same" / "summary.json"
    bad_summary.write_text("{not json")
    eps = res / "single" / "fn_changed" / "episodes.jsonl"
    bad_rec = dict(_episodes(res / "single" / "fn_changed")[0], path_length_m="long")
    eps.write_text(
        eps.read_text() + "garbage\n" + json.dumps({"success": True}) + "\n"
        + json.dumps(bad_rec) + "\n"
    )  # fmt: skip
    dec = res / "ablation" / "0" / "decisions_0_0.jsonl"
    dec.write_text(dec.read_text() + "{broken\n")
    bad_yaml = res / "ablation" / "multirun.yaml"
    bad_yaml.write_text("hydra: [unclosed\n")
    bad_csv_dir = res / "learning"
    (bad_csv_dir / "learning_curve.csv").write_text("a,b\n1,2\n")
    rep = build_report([res], tmp_path / "out")
    msgs = {p.path: p.message for p in rep.problems if p.kind == "bad file"}
    assert "unreadable JSON" in msgs[str(bad_summary)]
    assert msgs[f"{eps}:3"].startswith("line 3: unreadable JSON")
    assert "not an episode record" in msgs[f"{eps}:4"]
    assert "wrong type for path_length_m" in msgs[f"{eps}:5"]
    n_dec = len(dec.read_text().splitlines())
    assert "Table 3 leaves the file out" in msgs[f"{dec.resolve()}:{n_dec}"]
    assert "unreadable YAML" in msgs[str(bad_yaml)]
    assert "no cosine_similarity" in msgs[str(bad_csv_dir / "learning_curve.csv")]
    t1 = rep.tables["table1_first_search"]
    assert _row(t1, method="frontier_nearest", variant="")["episodes"] == 1
    assert _row(t1, method="get", variant="")["episodes"] == 1  # episodes.jsonl still read
    # the sweep's jobs are still read (their variants now come from the jobs' overrides)
    assert len(rep.tables["ablation"]) == 2
    assert str(bad_summary) in rep.markdown


def test_command_line(results: Path, tmp_path: Path) -> None:
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "experiments.report", str(results / "single"), "--out", str(out)]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert f"report: {out / 'report.md'}" in proc.stdout
    assert (out / "table2_repeated_search.csv").is_file()
    cmd = [sys.executable, "-m", "experiments.report", str(tmp_path / "nowhere"), "--out", str(out)]
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 1 and "nowhere: not a folder" in proc.stderr


def test_missing_runs_exit_non_zero_unless_allowed(results: Path, tmp_path: Path, capsys) -> None:
    from experiments.report import main

    res = _copy(results, tmp_path)
    shutil.rmtree(res / "ablation" / "0")  # a job the sweep asked for left no folder
    args = [str(res / "ablation"), "--out", str(tmp_path / "out")]
    assert main(args) == 2
    assert "no job folder" in capsys.readouterr().err
    assert main([*args, "--allow-missing"]) == 0
    assert main([str(results / "ablation"), "--out", str(tmp_path / "out")]) == 0  # complete


def test_weights_in_lambda_order_with_readable_labels(tmp_path: Path) -> None:
    from experiments.report import RunData, ordered_keys, setting_label, table_ablation

    keys = ["evaluator.w_turn", "evaluator.w_revisit", "scene", "evaluator.w_safety",
            "evaluator.w_order"]  # fmt: skip
    assert ordered_keys(keys) == ["evaluator.w_order", "evaluator.w_safety",
                                  "evaluator.w_revisit", "evaluator.w_turn", "scene"]  # fmt: skip
    assert (
        setting_label("evaluator.w_turn=0.0,evaluator.w_order=2.5,memory.params.fade_rate=0.3")
        == "λ1 order=2.5, λ4 turn=0.0, fade_rate=0.3"
    )
    ep = {"success": True, "path_length_m": 1.0, "time_s": 1.0, "spl": 1.0, "method": "get",
          "scene": "small", "episode": 0, "seed": 0}  # fmt: skip
    runs = []
    for w in ((2.5, 10.0, 3.0, 1.5), (0.0, 10.0, 3.0, 1.5)):
        names = ("w_turn", "w_safety", "w_order", "w_revisit")  # not in λ order on purpose
        vals = dict(zip(("w_order", "w_safety", "w_revisit", "w_turn"), w, strict=True))
        swept = {f"evaluator.{k}": str(vals[k]) for k in names}
        runs.append(RunData(path=tmp_path, episodes=[ep], swept=swept))
    rows = table_ablation(runs)
    assert [r["label"] for r in rows] == [
        "λ1 order=0.0, λ2 safety=10.0, λ3 revisit=3.0, λ4 turn=1.5",
        "λ1 order=2.5, λ2 safety=10.0, λ3 revisit=3.0, λ4 turn=1.5",
    ]
    assert [r["paper_weights"] for r in rows] == [False, True]
    assert rows[0]["setting"].startswith("evaluator.w_order=0.0,evaluator.w_safety=")


def _ep(
    seed: int, path: float, success: bool, method: str = "get", scene: str = "campus", k: int = 0
) -> dict:
    return {"success": success, "path_length_m": path, "time_s": path * 2, "spl": 0.5,
            "method": method, "scene": scene, "episode": k, "seed": seed}  # fmt: skip


def test_paired_comparisons_against_a_hand_computed_case(tmp_path: Path) -> None:
    """GET on seeds 0-2, frontier_tsp on seeds 0-3: the pairs are seeds 0-2, differences
    fn - GET = 2, 6, 4 (mean 4); seed 3 has no partner and is left out of the differences but
    counted in frontier_tsp's success (3 of 4, Wilson by hand [0.30, 0.95])."""
    from experiments.report import RunData, md_comparisons, paired_comparisons
    from experiments.stats import paired_difference

    get = RunData(
        path=tmp_path / "g",
        episodes=[_ep(s, p, True) for s, p in ((0, 100.0), (1, 200.0), (2, 300.0))],
    )
    fn = RunData(path=tmp_path / "f", episodes=[
        _ep(0, 102.0, True, "frontier_tsp"), _ep(1, 206.0, False, "frontier_tsp"),
        _ep(2, 304.0, True, "frontier_tsp"), _ep(3, 50.0, True, "frontier_tsp")])  # fmt: skip
    (row,) = paired_comparisons([get, fn], lambda m, v: m == "get", "first", n_resamples=2000)
    assert row["method"] == "frontier_tsp" and row["reference"] == "GET"
    assert row["pairs"] == 3 and row["path_diff"] == pytest.approx(4.0)
    ref = paired_difference([102.0, 206.0, 304.0], [100.0, 200.0, 300.0], n_resamples=2000)
    assert (row["path_low"], row["path_high"]) == pytest.approx((ref.low, ref.high))
    assert 2.0 <= row["path_low"] <= 4.0 <= row["path_high"] <= 6.0
    assert row["time_diff"] == pytest.approx(8.0)
    assert row["success_diff"] == pytest.approx(-1 / 3)
    assert row["success"] == "3/4 [0.30, 0.95]" and row["status"] == "ok"
    text = md_comparisons([row])
    assert "+4.0 [" in text and "frontier_tsp (FAEL)" in text
    # one pair: a difference without an interval
    (row,) = paired_comparisons([RunData(path=tmp_path, episodes=get.episodes[:1]),
                                 RunData(path=tmp_path, episodes=fn.episodes[:1])],
                                lambda m, v: m == "get")  # fmt: skip
    assert row["pairs"] == 1 and row["path_low"] is None and "no interval" in md_comparisons([row])


def test_results_page_puts_the_papers_numbers_beside_ours(results: Path, tmp_path: Path) -> None:
    from experiments.report import build_results

    root = tmp_path / "paper"
    shutil.copytree(results / "single", root / "first_search")
    shutil.copytree(results / "ablation", root / "ablation_weights")
    shutil.copytree(results / "learning", root / "dout_vs_dot")
    shutil.copytree(results / "learning", root / "proposer_learning")
    for f in (root / "first_search").rglob("*.json*"):  # pretend Scene 1
        f.write_text(f.read_text().replace('"small"', '"campus"'))
    res = build_results(root, tmp_path / "docs" / "results.md", "python -m experiments.paper")
    md = res.markdown
    assert "| Scene 1 (campus) | GET |" in md and "390.4 ± 15.4" in md  # paper Table 1, GET
    assert "912.5 ± 49.2" in md  # frontier_nearest (EFP)
    assert "## Table 2: repeated search, same task" in md
    assert "**Not a measurement.**" in md  # DoUT vs DoT follows from the parameters
    assert "### D alignment on one panorama (paper Fig. 5)" in md
    assert "(paper)" in md and "λ4 turn=1.5" in md  # ablation: λ labels, paper row marked
    missing = {p.path for p in res.problems if p.kind == "missing"}
    assert str(root / "module_timing") in missing and str(root / "proposer_ladder") in missing
    assert "| paper/module_timing | missing |" in md  # relative to the root, not a machine path
    assert str(root / "module_timing") not in md
    for name in ("bars_first_search", "ablation_heatmap", "learning_curves", "calls_per_task"):
        assert res.files[name].read_bytes()[:4] == b"\x89PNG", name


def test_term_changes_re_score_table1s_get_decisions(results: Path, tmp_path: Path) -> None:
    """The λ section's first table: Table 1's GET decisions re-scored under each term off,
    equal to experiments.rescore's CLI on the same run; a GET run without its sequences is a
    named problem, not a row."""
    from experiments.report import build_results, table_term_changes

    root = tmp_path / "paper"
    shutil.copytree(results / "single", root / "first_search")
    res = build_results(root, tmp_path / "docs" / "results.md", "cmd",
                        experiments=["first_search", "ablation_weights"])  # fmt: skip
    from experiments.rescore import main as rescore_main

    get = root / "first_search" / "get_same"
    assert rescore_main([str(get), "--out", str(tmp_path / "rs"), "--weights", "5"]) == 0
    meta = json.loads((tmp_path / "rs" / "rescore.json").read_text())
    named = {n["kind"]: n for n in meta["named"]}
    (row,) = table_term_changes(build_report([root], tmp_path / "o").runs, [])
    assert row["decisions"] == meta["num_decisions"] > 0
    assert row["agree_recorded"] == pytest.approx(named["paper"]["agree_recorded"]) == 1.0
    for k in ("off_order", "off_safety", "off_revisit", "off_turn"):
        assert row[k] == pytest.approx(named[k]["changed_vs_reference"])
    assert "λ2 safety off" in res.markdown and "How often each term changes" in res.markdown
    for f in get.glob("sequence_*.npz"):
        f.unlink()
    problems: list = []
    assert table_term_changes(build_report([root], tmp_path / "o2").runs, problems) == []
    assert len(problems) == 1 and "re-scoring" in problems[0].message


def test_ladder_plot_has_a_panel_per_scene_and_skips_rungs_without_tau():
    from experiments.report import plot_ladder

    row = {"scene": "campus", "label": "GET [proposer=oracle]", "path_length_avg_m": 170.0,
           "path_length_std_m": 60.0, "tau_proposer_to_oracle": 1.0}  # fmt: skip
    png = plot_ladder(
        [
            row,
            {**row, "scene": "buildings", "tau_proposer_to_oracle": 0.2},
            {**row, "label": "GET [proposer=heading]", "tau_proposer_to_oracle": None},
        ]
    )
    assert png is not None and png.startswith(b"\x89PNG")
    assert plot_ladder([{**row, "tau_proposer_to_oracle": None}]) is None  # nothing to place


def test_ladder_table_and_span_against_a_hand_computed_case(tmp_path: Path) -> None:
    """Two seeds per rung on the campus: the table's path, time and SPL are the rung's means,
    and the span check says yes only where oracle <= 0.5 x random and simulated lies between;
    a scene without the random rung gets no verdict."""
    from experiments.report import RunData, _md_ladder_span, ladder_span, table_ladder

    def rung(name: str, paths: tuple[float, float], scene: str = "campus") -> RunData:
        return RunData(
            path=tmp_path / f"{scene}-{name}",
            swept={"proposer": name, "scene": scene},
            episodes=[_ep(s, p, True, scene=scene) for s, p in enumerate(paths)],
        )

    runs = [rung("oracle", (100.0, 140.0)), rung("random", (500.0, 700.0)),
            rung("simulated", (300.0, 500.0)), rung("oracle", (90.0, 110.0), "buildings"),
            rung("simulated", (80.0, 100.0), "buildings")]  # fmt: skip
    rows = table_ladder(runs)
    oracle = next(r for r in rows if r["scene"] == "campus" and r["rung"] == "oracle")
    assert oracle["path_length_avg_m"] == pytest.approx(120.0)
    assert oracle["time_avg_s"] == pytest.approx(240.0) and oracle["spl"] == pytest.approx(0.5)
    span = {x["scene"]: x for x in ladder_span(rows)}
    assert span["campus"]["oracle_over_random"] == pytest.approx(0.2)
    assert span["campus"]["oracle_at_most_half"] and span["campus"]["simulated_between"]
    assert span["buildings"]["oracle_at_most_half"] is None  # no random rung
    # simulated outside the range is a "no"
    runs[2] = rung("simulated", (800.0, 900.0))
    (campus,) = [x for x in ladder_span(table_ladder(runs)) if x["scene"] == "campus"]
    assert campus["oracle_at_most_half"] and campus["simulated_between"] is False
    assert "**no**" in _md_ladder_span([campus])[0]


def test_remembered_old_places_count_seeds_whose_first_find_the_task_map_holds(tmp_path):
    """Seed 0 found its target before the move, seed 1 did not, seed 2's target never moves
    (not counted): 1 of 2."""
    from experiments.report import RunData, remembered_old_places

    rows = ((0, 0, True, False), (0, 1, False, True), (1, 0, False, False),
            (1, 1, True, True), (2, 0, True, False), (2, 1, True, False))  # fmt: skip
    eps = [{**_ep(s, 100.0, ok, k=k), "target_moved": moved} for s, k, ok, moved in rows]
    assert remembered_old_places([RunData(path=tmp_path, episodes=eps)]) == (1, 2)
    assert remembered_old_places([RunData(path=tmp_path, episodes=eps[2:4])]) == (0, 1)


def test_tours_against_no_fading_count_reordered_tours_of_later_episodes(tmp_path: Path):
    """Fade 0.3 against 0.0 on seed 0: episode 0 (no tour; left out even where it differs),
    episode 1 the same tour up to float noise, episode 2 the same targets in another order:
    2 pairs, 1 tour that differs; the faded tour targets are counted on each side; fade 0.3's
    episode 1 faded 1 of its 2 targets with episode 2 to follow (a partial fade), episode 2 (1
    of 2) is the seed's last."""
    from experiments.report import RunData, _md_fading_tours, _variant_is, tours_against

    def run(fade: str, tours: list[list[list[float]]], faded: list[int]) -> RunData:
        eps = [{**_ep(0, 100.0, True, k=k),
                "experienced": {"targets_xy_m": t, "faded_xy_m": [[0.0, 0.0]] * f}}
               for k, (t, f) in enumerate(zip(tours, faded, strict=True))]  # fmt: skip
        return RunData(path=tmp_path / fade, episodes=eps,
                       swept={"memory.params.fade_rate": fade})  # fmt: skip

    a, b = [1.0, 2.0], [30.0, 4.0]
    none = run("0.0", [[a], [a, b], [a, b]], [0, 1, 2])
    some = run("0.3", [[b], [[1.001, 2.0], b], [b, a]], [0, 1, 1])
    (row,) = tours_against([none, some], _variant_is("fade_rate", "0.0"))
    assert (row["pairs"], row["tours_differ"]) == (2, 1)
    assert (row["faded"], row["faded_reference"]) == (2, 3)
    assert row["partial_fades"] == 1
    assert "does not measure fading" not in "\n".join(_md_fading_tours([row]))
    assert "does not measure fading" in "\n".join(_md_fading_tours([{**row, "partial_fades": 0}]))
    assert tours_against([some], _variant_is("fade_rate", "0.0")) == []  # no reference cell
    for r in (none, some):  # the moved rule keeps only the moved target's episodes: 1 and 2
        r.episodes[1]["target_moved"] = r.episodes[2]["target_moved"] = True
        r.episodes[1]["episode"] = 5  # not an index rule: a moved episode at any index
    (row,) = tours_against([none, some], _variant_is("fade_rate", "0.0"), "moved")
    assert (row["pairs"], row["tours_differ"], row["partial_fades"]) == (2, 1, 0)


def test_tour_discount_names_the_runs_beta_and_the_largest_factor(tmp_path: Path) -> None:
    """β = 0.5: weights change a leg's cost by at most 2x; runs with two βs or none: no line."""
    from experiments.report import RunData, _md_tour_discount

    def run(beta: float | None) -> RunData:
        return RunData(path=tmp_path, episodes=[], config={"tsp": {"beta": beta}})

    assert "1/(1 − β) = 2.0" in _md_tour_discount([run(0.5), run(0.5)])
    assert "`tsp.beta` = 0.5" in _md_tour_discount([run(0.5)])
    assert _md_tour_discount([run(0.5), run(0.25)]) == ""
    assert _md_tour_discount([run(None)]) == "" and _md_tour_discount([]) == ""


def test_table2_parts_speak_of_their_own_episodes_and_leave_moved_targets_out(tmp_path: Path):
    """A same-task run's row for the same part is "ok" (no word of the changed part); a
    moved-target run (the fading experiment) has no row: its repeated episodes are of neither
    part, and a row without data would be reported missing on a complete root."""
    from experiments.report import RunData, table_repeated_search

    same = RunData(path=tmp_path / "s", episodes=[_ep(0, 100.0, True, k=k) for k in (0, 1)])
    (row,) = table_repeated_search([same], ("same",))
    assert row["same_episodes"] == 1 and row["status"] == "ok"
    (row,) = table_repeated_search([same])
    assert row["status"].startswith("partial") and "changed-task" in row["status"]
    moved = RunData(
        path=tmp_path / "m",
        episodes=[{**_ep(0, 100.0, True, k=k), "move_target": True} for k in (0, 1)],
    )
    assert table_repeated_search([moved]) == []
    assert len(table_repeated_search([moved, same])) == 1


def test_goal_shares_count_gets_first_time_cycles_by_source(results: Path, tmp_path: Path):
    """The Table 1 sections' goal-source table: GET's first-time episodes' cycles before the
    target was identified, counted from the decision files directly; a missing file is a
    named problem, not a silent zero."""
    from collections import Counter

    from experiments.report import table_goal_shares

    root = _copy(results, tmp_path)
    runs = build_report([root / "single"], tmp_path / "o").runs
    (row,) = table_goal_shares(runs, problems := [])
    assert problems == []
    want: Counter = Counter()
    get = root / "single" / "get_same"
    for e in _episodes(get):
        if e["episode"] != 0:
            continue
        for line in (get / f"decisions_{e['seed']}_0.jsonl").read_text().splitlines():
            r = json.loads(line)
            if r.get("approach") in ("identified", "via"):
                break
            want[r.get("goal_source") or r["mode"]] += 1
    n = sum(want.values())
    assert row["cycles"] == n > 0 and row["episodes"] == 1
    assert row["shares"] == pytest.approx({k: v / n for k, v in want.items()})
    paper = sum(v for k, v in want.items() if k.split(":")[0] in ("dout", "experienced",
                                                                   "coverage")) / n  # fmt: skip
    assert row["paper_modes"] == pytest.approx(paper) == row["min_episode_paper_modes"]
    for f in get.glob("decisions_*_0.jsonl"):
        f.unlink()
    runs = build_report([root / "single"], tmp_path / "o2").runs
    assert table_goal_shares(runs, problems) == []
    assert len(problems) == 1 and "goal sources: no decisions" in problems[0].message
