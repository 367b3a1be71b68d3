from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from get_jax.dout.evaluator import Evaluator
from get_jax.dout.loop import LoopConfig, dout_decide
from get_jax.dout.protocol import FeedbackMemory, Task
from get_jax.dout.sequence import DecisionSequence, synthetic_sequence
from get_jax.dout.simulated import SimulatedProposer, SimulatedProposerConfig

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def run(seq, **kw):
    p = SimulatedProposer(SimulatedProposerConfig(**kw))
    ev, mem = Evaluator(), FeedbackMemory()
    recs = [
        dout_decide(
            p, ev, seq.task(t), seq.observation(t), seq.segments(t), mem, LoopConfig()
        ).record
        for t in range(seq.num_decisions)
    ]
    return p, recs


def series(recs, key):
    return np.array([np.nan if r[key] is None else r[key] for r in (x.to_dict() for x in recs)])


def test_config_file_instantiates():
    cfg = OmegaConf.to_container(OmegaConf.load(CONFIGS / "proposer" / "simulated.yaml"))
    c = SimulatedProposerConfig.from_config(cfg)
    assert c.learning and c.relevance["vehicle"]["parking"] == 0.9


def test_deterministic_given_seed():
    seq = synthetic_sequence(3, 2, 5)
    _, a = run(seq, seed=7)
    _, b = run(seq, seed=7)
    _, c = run(seq, seed=8)
    ta = [r.attempts[0]["text"] for r in a]
    assert ta == [r.attempts[0]["text"] for r in b]
    assert ta != [r.attempts[0]["text"] for r in c]


def test_relevance_table_drives_the_first_choice():
    p = SimulatedProposer(
        SimulatedProposerConfig(score_noise=0.0, format_error_rate=0.0, w0=(-1.0, 0.0, 0.0))
    )
    names = ("road", "vehicle", "parking", "building")
    hist = np.zeros((11, 4), np.float32)
    hist[:, 3] = 1.0
    hist[8] = [0.2, 0.3, 0.5, 0.0]
    from get_jax.dout.protocol import ProposerObservation

    obs = ProposerObservation(11, class_histogram=hist, class_names=names)
    r = p.propose(Task("vehicle", "Find the target vehicle."), obs, FeedbackMemory())
    assert "{D8;" in r.text
    rel = p.relevance_vector(
        Task("classroom", "Find classroom A-105.", "A-105"),
        ("sign_building_A", "sign_building_B", "door", "wall", "lawn", "ground"),
    )
    # another building's sign is a pattern match; an unlisted class is worth 0
    assert rel.tolist() == pytest.approx([1.0, -0.3, 0.7, 0.3, -0.2, 0.0])


def test_near_uniform_relevance_gives_no_preference():
    """Relevance differences below relevance_floor are not magnified into a strong choice."""
    p = SimulatedProposer(SimulatedProposerConfig(score_noise=0.0, format_error_rate=0.0))
    from get_jax.dout.protocol import ProposerObservation

    names = ("road", "vehicle")
    hist = np.zeros((11, 2), np.float32)
    hist[:, 0] = 1.0
    hist[3, 1] = 1e-5  # one vehicle pixel in 100,000: not noticed
    obs = ProposerObservation(11, class_histogram=hist, class_names=names)
    z = p.features(Task("vehicle", "Find the target vehicle."), obs, noise=False)
    assert np.abs(z[:, 0]).max() < 0.5
    hist[3, 1] = 0.3
    z = p.features(Task("vehicle", "Find the target vehicle."), obs, noise=False)
    assert z[3, 0] > 3.0


@pytest.mark.parametrize("scene", ["campus", "buildings"])
def test_every_relevance_key_names_a_class_of_its_scene(scene):
    """The default relevance table speaks the scenes' class names (a misspelt key is silently
    irrelevant, so check it against configs/scene/<scene>.yaml)."""
    import fnmatch

    import yaml

    root = Path(__file__).resolve().parents[2] / "configs"
    from get_jax.sim.scene_spec import SceneSpec

    # the YAML holds only what differs from SceneSpec's defaults: read it through the schema
    spec = SceneSpec.from_config(yaml.safe_load((root / "scene" / f"{scene}.yaml").read_text()))
    spec = {"class_names": spec.class_names, "target_class": spec.target_class}
    classes = [c.lower() for c in spec["class_names"]]
    prop = yaml.safe_load((root / "proposer" / "simulated.yaml").read_text())
    target = {"vehicle": "vehicle", "door": "classroom"}[spec["target_class"]]
    for key in prop["relevance"][target]:
        key = key.replace("{instance_prefix}", "a").lower()
        assert any(fnmatch.fnmatchcase(c, key) for c in classes), (scene, key)


def test_learning_on_rises_and_settles_learning_off_does_not():
    seq = synthetic_sequence(0, 10, 10)
    p_on, on = run(seq, seed=1, learning=True)
    p_off, off = run(seq, seed=1, learning=False)
    for key in ("kendall_tau", "cosine_similarity"):
        a, b = series(on, key), series(off, key)
        early_on, late_on = np.nanmean(a[:20]), np.nanmean(a[-40:])
        early_off, late_off = np.nanmean(b[:20]), np.nanmean(b[-40:])
        assert late_on - early_on > 0.03, (key, early_on, late_on)
        assert late_on > late_off + 0.03, (key, late_on, late_off)
        assert abs(late_off - early_off) < 0.03, (key, early_off, late_off)
        # settles: the last two quarters differ little
        assert abs(np.nanmean(a[-40:-20]) - np.nanmean(a[-20:])) < 0.05
    assert p_on.updates > 90 and p_off.updates == 0
    # mandatory stage: with learning the format errors die out, without they persist
    calls_on, calls_off = series(on, "calls"), series(off, "calls")
    assert calls_on[-50:].mean() < 1.05 and calls_off[-50:].mean() > 1.3


def test_sequence_roundtrip(tmp_path):
    seq = synthetic_sequence(1, 2, 3, scene="buildings")
    path = seq.save(tmp_path / "seq.npz")
    back = DecisionSequence.load(path)
    assert back.tasks == seq.tasks and back.class_names == seq.class_names and back.synthetic
    np.testing.assert_array_equal(back.obstacle_distance_m, seq.obstacle_distance_m)
    np.save(tmp_path / "bad.npy", np.zeros(3))
    import pytest

    with pytest.raises(ValueError):
        np.savez(tmp_path / "bad.npz", x=np.zeros(3))
        DecisionSequence.load(tmp_path / "bad.npz")


def test_images_roundtrip_and_probe_ranking_draws_no_randomness(tmp_path):
    seq = synthetic_sequence(1, 1, 3, images=True)
    back = DecisionSequence.load(seq.save(tmp_path / "s.npz"))
    assert back.images == seq.images and back.observation(2).image[:2] == b"\xff\xd8"
    p = SimulatedProposer()
    state = p.rng.bit_generator.state
    assert p.ranking(seq.task(0), seq.observation(0)) == p.ranking(seq.task(0), seq.observation(0))
    assert p.rng.bit_generator.state == state


def test_the_instances_own_cue_outranks_generic_relevance():
    """A few pixels of building A's sign beat a segment full of doors for classroom A-105."""
    p = SimulatedProposer(SimulatedProposerConfig(score_noise=0.0, format_error_rate=0.0))
    from get_jax.dout.protocol import ProposerObservation

    names = ("corridor", "door", "door_sign", "sign_building_A", "sign_building_D")
    hist = np.zeros((11, 5), np.float32)
    hist[:, 0] = 0.3
    hist[[2, 6, 7], 1] = 0.2  # doors
    hist[[2, 6, 7], 2] = 0.01  # door signs
    hist[4, 3] = 3e-4  # building A's sign, far off
    hist[6, 4] = 0.05  # building D's sign, close
    obs = ProposerObservation(11, class_histogram=hist, class_names=names)
    task = Task("classroom", "Find classroom A-105.", "A-105")
    assert p.ranking(task, obs)[0] == 4
    assert p.cue_vector(task, names).tolist() == [0, 0, 0, 1, 0]
    assert p.cue_vector(Task("vehicle", "Find the target vehicle."), names).sum() == 0


def test_a_sign_is_read_only_where_it_is_tall_enough_in_the_image():
    """Building A's sign in D2 and building C's in D8, same pixel share: with both legible the
    own sign's direction wins; with A's sign too short to read, D2 is no better than the rest,
    and C's (legible, another building) is ranked below them."""
    p = SimulatedProposer(
        SimulatedProposerConfig(score_noise=0.0, format_error_rate=0.0, w0=(-1.0, 0.0, 0.0))
    )
    from get_jax.dout.protocol import ProposerObservation

    names = ("floor", "sign_building_A", "sign_building_C")
    hist = np.zeros((11, 3), np.float32)
    hist[:, 0] = 0.5
    hist[2, 1] = hist[8, 2] = 0.003
    task = Task("classroom", "Find the target classroom A-105.", "A-105")
    rows = np.zeros((11, 3), np.float32)
    rows[2, 1] = rows[8, 2] = 12.0
    tall = ProposerObservation(11, class_histogram=hist, class_names=names, class_rows_px=rows)
    assert p.ranking(task, tall)[0] == 2 and p.ranking(task, tall)[-1] == 8
    rows[2, 1] = 5.0  # A's sign spans 5 rows: unreadable
    short = ProposerObservation(11, class_histogram=hist, class_names=names, class_rows_px=rows)
    order = p.ranking(task, short)
    assert order[0] != 2 and order[-1] == 8
    z = p.features(task, short, noise=False)
    assert z[2, 0] == pytest.approx(z[0, 0])  # D2 reads like a segment without a sign
    assert p.legible(short)[2].tolist() == [True, False, False]  # floor only
    assert p.legible(short)[8].tolist() == [True, False, True]  # C's sign, 12 rows
    with pytest.raises(ValueError, match="class_rows_px must be"):
        p.features(task, ProposerObservation(11, class_histogram=hist, class_names=names,
                                             class_rows_px=rows[:, :2]))  # fmt: skip
