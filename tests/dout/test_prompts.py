import dataclasses

import numpy as np
import pytest

from get_jax.dout.prompts import (
    ImageConfig,
    PromptTemplate,
    build_prompt,
    encode_panorama,
    request_key,
)
from get_jax.dout.protocol import EvaluatorFeedback, FeedbackMemory, Task

TASK = Task("classroom", "Find classroom A-105.", "A-105")


def test_template_from_config_and_contents():
    t = PromptTemplate.load("dout_v1")
    assert t.version == "dout-v1"
    mem = FeedbackMemory(2, 2)
    mem.add_evaluation(EvaluatorFeedback(3, (4, 5, 6), (5, 4, 6), (1.0, 2.5, None)))
    mem.add_mandatory("The list has 3 items but there are 11 segments.")
    p = build_prompt(t, TASK, 11, mem)
    assert "Find classroom A-105." in p.user
    assert "D0 to D10" in p.user and "D5 is straight ahead" in p.user
    assert "{D5; D4; D6; D3; D7; D2; D8; D1; D9; D0; D10}" in p.user
    assert "decision 3" in p.user and "{D5; D4; D6}" in p.user and "[1.00, 2.50, n/a]" in p.user
    assert "3 items" in p.user
    assert "$" not in p.user and "$" not in p.system
    empty = build_prompt(t, TASK, 11, FeedbackMemory())
    assert "Feedback" not in empty.user
    assert request_key(p, b"img") != request_key(empty, b"img") != request_key(empty, b"img2")


@pytest.mark.parametrize("name", ["dout_v1", "dout_v2"])
def test_every_shipped_template_loads_with_its_own_version(name):
    t = PromptTemplate.load(name)
    assert t.version == name.replace("_", "-")
    p = build_prompt(t, TASK, 11, FeedbackMemory())
    assert "$" not in p.user and "$" not in p.system


def test_the_marks_each_prompt_version_explains():
    """v2 explains the grey checked objects."""
    v1, v2 = (PromptTemplate.load(f"dout_v{i}").system for i in (1, 2))
    assert "grey" not in v1 and "grey" in v2


def test_bad_templates_refused():
    t = PromptTemplate.load("dout_v1")
    with pytest.raises(ValueError, match="unknown placeholder"):
        PromptTemplate.from_config({**dataclasses.asdict(t), "user": "$tsk"})
    with pytest.raises(ValueError, match="missing"):
        PromptTemplate.from_config({"version": "x"})
    with pytest.raises(ValueError, match="odd"):
        build_prompt(t, TASK, 10, FeedbackMemory())


def test_image_goes_through_the_perception_renderer():
    from get_jax.perception.panorama import PanoramaSpec

    spec = PanoramaSpec(width_px=220, height_px=110, n_segments=11)
    rgb = np.zeros((110, 220, 3), np.uint8)
    jpg = encode_panorama(rgb, spec, ImageConfig(width=110, height=55, format="jpeg", quality=70))
    png = encode_panorama(rgb, spec, ImageConfig(width=110, height=55, format="png"))
    assert jpg[:2] == b"\xff\xd8" and png[:4] == b"\x89PNG"
    assert ImageConfig(format="png").mime == "image/png"


def test_observation_from_panorama():
    from get_jax.dout.prompts import observation_from_panorama
    from get_jax.perception.panorama import PanoramaSpec

    spec = PanoramaSpec(width_px=220, height_px=110, n_segments=11)
    mask = np.full((110, 220), -1, np.int32)
    mask[:, :20] = 1
    obs = observation_from_panorama(
        spec,
        np.zeros((110, 220, 3), np.uint8),
        mask,
        ("road", "vehicle"),
        np.full(11, 3.0),
        ImageConfig(width=110, height=55),
        decision_id=4,
    )
    assert obs.class_histogram.shape == (11, 2) and obs.class_histogram[0, 1] == 1.0
    assert obs.class_histogram[5].sum() == 0.0 and obs.image[:2] == b"\xff\xd8"
    assert obs.decision_id == 4 and obs.num_segments == 11
