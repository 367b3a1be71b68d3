import csv
import json
from pathlib import Path

from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

from experiments.dout_learning import run_learning
from get_jax.dout.sequence import synthetic_sequence

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def config(tmp_path, *overrides):
    with initialize_config_dir(str(CONFIGS), version_base=None):
        cfg = compose(
            config_name="dout_learning",
            overrides=[
                f"out_dir={tmp_path}",
                "sequence.num_tasks=4",
                "sequence.decisions_per_task=4",
                *overrides,
            ],
        )
    return OmegaConf.to_container(cfg, resolve=True)


def test_writes_learning_curve_png_csv_and_records(tmp_path):
    summary = run_learning(config(tmp_path))
    for name in ("learning_curve.png", "calls_per_task.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
    rows = list(csv.DictReader((tmp_path / "learning_curve.csv").open()))
    assert len(rows) == 2 * 16 and {r["variant"] for r in rows} == {"learning_on", "learning_off"}
    assert set(rows[0]) >= {"decision", "task", "cosine_similarity", "kendall_tau", "calls"}
    recs = [
        json.loads(x) for x in (tmp_path / "records_learning_on.jsonl").read_text().splitlines()
    ]
    assert len(recs) == 16 and recs[0]["prompt_version"] == "dout-v1" and "evaluation" in recs[0]
    assert (tmp_path / "records_dot.jsonl").exists() and (tmp_path / "sequence.npz").exists()
    assert summary["sequence"]["synthetic"] and set(summary["tasks_to_convergence"]) == {
        "dout_learning_on",
        "dout_learning_off",
        "dot",
    }
    assert json.loads((tmp_path / "summary.json").read_text()) == summary


def test_runs_on_a_recorded_sequence(tmp_path):
    path = synthetic_sequence(2, 2, 3, scene="buildings").save(tmp_path / "rec.npz")
    out = tmp_path / "out"
    summary = run_learning(
        config(
            out,
            f"sequence.path={path}",
            "sequence.decisions_per_task=3",
            "dot=false",
            "variants=[learning_on]",
        )
    )
    assert summary["sequence"]["decisions"] == 6 and summary["sequence"]["tasks"] == 2
    assert not (out / "sequence.npz").exists()


def test_probe_propositions_fig5(tmp_path):
    run_learning(config(tmp_path, "probe_every=4", "dot=false"))
    rows = list(csv.DictReader((tmp_path / "probe_propositions.csv").open()))
    assert [int(r["decision"]) for r in rows if r["variant"] == "learning_on"] == [0, 4, 8, 12]
    assert rows[0]["D"].startswith("{D") and rows[0]["D_star"].startswith("{D")


def test_a_real_model_profile_over_a_recorded_sequence_with_images(tmp_path):
    from get_jax.dout.loopback import ChatServer, Scripted, completion

    path = synthetic_sequence(4, 2, 2, images=True).save(tmp_path / "rec.npz")
    # one reply for every role: a valid list, and "VALID" for the Critic
    reply = completion("VALID. D5 ahead. {D5; D4; D6; D3; D7; D2; D8; D1; D9; D0; D10}")
    with ChatServer([Scripted(body=reply)]) as srv:
        cfg = config(
            tmp_path / "out",
            "proposer=vllm",
            f"proposer.base_url={srv.base_url}",
            "proposer.timeout_s=5",
            f"sequence.path={path}",
            "sequence.decisions_per_task=2",
        )
        summary = run_learning(cfg)
        reqs = srv.requests
    # 4 decisions x 2 variants (DoUT, 1 call each) + 4 DoT cycles x 4 calls
    assert len(reqs) == 8 + 16
    assert all(r["json"]["messages"][-1]["content"][-1]["type"] == "image_url" for r in reqs)
    off = [r for r in reqs[4:8]]
    assert all(
        "Feedback from the Evaluator" not in r["json"]["messages"][1]["content"][0]["text"]
        for r in off
    )
    assert "Feedback from the Evaluator" in reqs[3]["json"]["messages"][1]["content"][0]["text"]
    assert summary["proposer"]["kind"] == "openai"
    assert summary["calls_per_decision_last_fifth"]["dot"] == 4.0
