"""OpenAIProposer against a real loopback HTTP server (127.0.0.1) speaking chat completions."""

import time
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

from get_jax.dout.advisory import AdvisoryInputs
from get_jax.dout.evaluator import Evaluator
from get_jax.dout.factory import make_proposer
from get_jax.dout.loop import LoopConfig, dout_decide
from get_jax.dout.loopback import ChatServer, Scripted, completion
from get_jax.dout.openai_client import OpenAIProposer, OpenAIProposerConfig, ProposerConfigError
from get_jax.dout.protocol import FeedbackMemory, ProposerObservation, Task

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
N = 11
GOOD = "D4 shows a parking area. {D4; D5; D6; D7; D3; D8; D9; D10; D2; D1; D0}"
TASK = Task("vehicle", "Find the target vehicle.")
IMAGE = b"\xff\xd8\xff\xe0fake-jpeg-bytes"


def proposer(srv, **kw):
    cfg = dict(
        name="loop",
        base_url=srv.base_url,
        model="test-vlm",
        api_key_env=None,
        timeout_s=1.0,
        max_retries=2,
        decision_budget_s=5.0,
        max_tokens=77,
        backoff_s=0.01,
        max_reply_chars=500,
        price_input_per_mtok_usd=1.0,
        price_output_per_mtok_usd=2.0,
    )
    cfg.update(kw)
    return OpenAIProposer(OpenAIProposerConfig(**cfg))


def ask(p, memory=None, deadline=None):
    obs = ProposerObservation(N, image=IMAGE, image_mime="image/jpeg")
    return p.propose(TASK, obs, memory or FeedbackMemory(), deadline=deadline)


def test_request_shape_and_usage():
    with ChatServer(
        [Scripted(body=completion(GOOD, prompt_tokens=1000, completion_tokens=50))]
    ) as srv:
        r = ask(proposer(srv))
        req = srv.requests[0]
    assert r.error is None and r.text == GOOD and r.calls == 1
    assert r.usage.prompt_tokens == 1000 and r.usage.completion_tokens == 50
    assert r.cost_usd == pytest.approx((1000 * 1.0 + 50 * 2.0) / 1e6)
    assert r.prompt_version == "dout-v1" and len(r.prompt_key) == 64
    assert req["path"] == "/v1/chat/completions"
    body = req["json"]
    assert body["model"] == "test-vlm" and body["max_tokens"] == 77
    assert body["messages"][0]["role"] == "system"
    parts = body["messages"][1]["content"]
    assert parts[0]["type"] == "text" and "D5 is straight ahead" in parts[0]["text"]
    assert "{D5; D4; D6;" in parts[0]["text"]  # the required format
    img = [p for p in parts if p["type"] == "image_url"]
    assert len(img) == 1 and img[0]["image_url"]["url"].startswith("data:image/jpeg;base64,")


def test_feedback_memory_is_in_the_next_request():
    mem = FeedbackMemory()
    with ChatServer([Scripted(body=completion(GOOD))]) as srv:
        p = proposer(srv)
        ev = Evaluator()
        seg = segment_inputs()
        obs = ProposerObservation(N, image=IMAGE, decision_id=7)
        res = dout_decide(p, ev, TASK, obs, seg, mem, LoopConfig())
        ask(p, mem)
        text = srv.requests[-1]["json"]["messages"][1]["content"][0]["text"]
    assert "decision 7" in text and "{D4; D5;" in text
    assert res.record.calls == 1 and res.record.cost_usd > 0


def test_max_completion_tokens_param():
    with ChatServer([Scripted(body=completion(GOOD))]) as srv:
        ask(proposer(srv, max_tokens_param="max_completion_tokens"))
        body = srv.requests[0]["json"]
    assert body["max_completion_tokens"] == 77 and "max_tokens" not in body


@pytest.mark.parametrize(
    "fault, code",
    [
        (Scripted(body=completion(GOOD), delay_s=1.6), "timeout"),
        (Scripted(status=500, body={"error": {"message": "boom"}}), "server_error"),
        (Scripted(status=503, body=b"<html>Service Unavailable</html>"), "server_error"),
        (Scripted(status=200, body=b"<html>captive portal</html>"), "invalid_body"),
        (Scripted(status=200, body=b"{not json", content_type="application/json"), "invalid_body"),
        (Scripted(body={"unexpected": True}), "invalid_body"),
        (Scripted(body=completion("x", choices=False)), "empty_choices"),
        (Scripted(body=completion(None)), "no_content"),
        (
            Scripted(
                status=429, body={"error": {"message": "slow"}}, headers={"retry-after": "0.05"}
            ),
            "rate_limited",
        ),
    ],
)
def test_retryable_fault_then_success(fault, code):
    with ChatServer([fault, Scripted(body=completion(GOOD))]) as srv:
        r = ask(proposer(srv))
        n = len(srv.requests)
    assert r.error is None and r.text == GOOD and r.calls == 2 and n == 2, code


@pytest.mark.parametrize(
    "fault, code",
    [
        (Scripted(body=completion(GOOD), delay_s=1.6), "timeout"),
        (Scripted(status=502, body=b"<html>Bad Gateway</html>"), "server_error"),
        (Scripted(body=completion(None)), "no_content"),
        (Scripted(body=completion("x", choices=False)), "empty_choices"),
    ],
)
def test_retryable_fault_persisting_gives_up_with_code(fault, code):
    with ChatServer([fault]) as srv:
        r = ask(proposer(srv, max_retries=2))
        n = len(srv.requests)
    assert r.text is None and r.error == code and r.calls == 3 and n == 3


@pytest.mark.parametrize(
    "fault, code, has_text",
    [
        (
            Scripted(status=400, body={"error": {"message": "image too large"}}),
            "bad_request",
            False,
        ),
        (Scripted(status=401, body={"error": {"message": "bad key"}}), "auth", False),
        (Scripted(body=completion(None, refusal="I can't help with that.")), "refusal", False),
        (Scripted(body=completion("{D4; D5; D6", finish_reason="length")), "truncated", True),
        (Scripted(body=completion("blah " * 200 + GOOD)), "too_long", True),
    ],
)
def test_non_retryable_fault_is_reported_at_once(fault, code, has_text):
    with ChatServer([fault, Scripted(body=completion(GOOD))]) as srv:
        r = ask(proposer(srv))
        n = len(srv.requests)
    assert r.error == code and r.calls == 1 and n == 1
    assert (r.text is not None) == has_text
    assert r.error_detail


def test_retry_after_beyond_budget_gives_up_without_waiting():
    slept = []
    with ChatServer(
        [Scripted(status=429, body={"error": {"message": "slow"}}, headers={"retry-after": "30"})]
    ) as srv:
        p = proposer(srv, decision_budget_s=2.0)
        p._sleep = slept.append
        t0 = time.monotonic()
        r = ask(p)
    assert r.error == "rate_limited" and "budget" in r.error_detail and r.calls == 1
    assert slept == [] and time.monotonic() - t0 < 1.5


def test_retry_after_header_is_honoured():
    slept = []
    script = [
        Scripted(status=429, body={"error": {"message": "slow"}}, headers={"retry-after": "0.25"}),
        Scripted(body=completion(GOOD)),
    ]
    with ChatServer(script) as srv:
        p = proposer(srv)
        p._sleep = slept.append
        r = ask(p)
    assert r.error is None and slept == [0.25]


def test_deadline_caps_the_whole_call():
    with ChatServer([Scripted(body=completion(GOOD), delay_s=2.0)]) as srv:
        t0 = time.monotonic()
        r = ask(proposer(srv, timeout_s=5.0, max_retries=5), deadline=time.monotonic() + 0.6)
        dt = time.monotonic() - t0
    assert r.error == "timeout" and dt < 1.5
    r = ask(proposer(srv), deadline=time.monotonic() - 1.0)
    assert r.error == "budget_exhausted" and r.calls == 0


def test_connection_refused_is_a_defined_outcome():
    with ChatServer([]) as srv:
        url = srv.base_url
    p = OpenAIProposer(
        OpenAIProposerConfig(
            base_url=url, api_key_env=None, timeout_s=0.3, max_retries=1, backoff_s=0.01
        )
    )
    r = ask(p)
    assert r.error == "connection" and r.calls == 2


def test_loop_falls_back_on_every_fault_never_raises():
    faults = [
        Scripted(status=400, body={"error": {"message": "bad"}}),
        Scripted(body=completion(None, refusal="no")),
        Scripted(status=500, body=b"<html>x</html>"),
        Scripted(body=completion("I think D4.")),  # mandatory violation each time
    ]
    for f in faults:
        with ChatServer([f]) as srv:
            p = proposer(srv, max_retries=1)
            seg = segment_inputs()
            res = dout_decide(
                p,
                Evaluator(),
                TASK,
                ProposerObservation(N, image=IMAGE),
                seg,
                FeedbackMemory(),
                LoopConfig(max_mandatory_retries=2),
            )
        assert res.record.fallback_reason is not None
        assert sorted(res.ranking.tolist()) == list(range(N))


def test_missing_api_key_fails_at_construction(monkeypatch):
    monkeypatch.delenv("GET_JAX_TEST_MISSING_KEY", raising=False)
    with pytest.raises(ProposerConfigError, match="GET_JAX_TEST_MISSING_KEY"):
        OpenAIProposer(OpenAIProposerConfig(api_key_env="GET_JAX_TEST_MISSING_KEY"))
    monkeypatch.setenv("GET_JAX_TEST_MISSING_KEY", "sk-test")
    OpenAIProposer(OpenAIProposerConfig(api_key_env="GET_JAX_TEST_MISSING_KEY"))


@pytest.mark.parametrize(
    "name", ["gpt-4o", "gpt-4o-mini", "kimi", "vllm", "ollama", "learnlm", "simulated"]
)
def test_every_profile_instantiates(name, monkeypatch):
    from hydra import compose, initialize_config_dir

    for env in ("OPENAI_API_KEY", "MOONSHOT_API_KEY", "GEMINI_API_KEY"):
        monkeypatch.setenv(env, "sk-test")
    with initialize_config_dir(str(CONFIGS), version_base=None):
        cfg = compose(config_name=None, overrides=[f"+proposer={name}"])
    cfg = OmegaConf.to_container(cfg.proposer, resolve=True)
    p = make_proposer(cfg)
    assert p.name == cfg["name"]
    if cfg["kind"] == "openai":
        assert p.config.model == cfg["model"] and p.config.image.width > 0
    if name == "learnlm":
        assert p.config.gateway


def segment_inputs() -> AdvisoryInputs:
    return AdvisoryInputs.of(
        obstacle_distance_m=np.full(N, 5.0),
        cover_area_m2=np.full(N, 10.0),
        overlap_area_m2=np.zeros(N),
        segment_yaw_rad=np.zeros(N),
        prev_heading_rad=0.0,
    )


@pytest.mark.parametrize(
    ("overrides", "size", "mime"),
    [
        (["proposer.image.width=320", "proposer.image.height=160", "proposer.image.format=png"],
         (320, 160), "image/png"),
        ([], (768, 384), "image/jpeg"),  # the ollama profile's own image
    ],
)  # fmt: skip
def test_profile_image_settings_reach_the_request(overrides, size, mime):
    """The proposer profile's ``image:`` (size, format) is what the search renders and the
    request carries (get_jax.search.get.vlm_render_config), not perception.render's."""
    import base64

    import cv2
    from hydra import compose, initialize_config_dir

    from get_jax.perception.panorama import PanoramaSpec, config_from_dict
    from get_jax.perception.render import render_for_vlm
    from get_jax.search.get import vlm_render_config

    with initialize_config_dir(str(CONFIGS), version_base="1.3"):
        cfg = compose(config_name="config", overrides=["proposer=ollama", *overrides])
    cfg = OmegaConf.to_container(cfg, resolve=True)
    perception = config_from_dict(cfg["perception"])
    with ChatServer([Scripted(body=completion(GOOD))]) as srv:
        p = make_proposer({**cfg["proposer"], "base_url": srv.base_url})
        rc = vlm_render_config(p, perception.render)
        assert rc is not perception.render
        spec = PanoramaSpec(width_px=720, height_px=360, n_segments=N)
        rgb = np.random.default_rng(0).integers(0, 255, (360, 720, 3), dtype=np.uint8)
        data = render_for_vlm(rgb, spec, rc.out_width_px, rc.out_height_px, rc.fmt, rc.quality)
        obs = ProposerObservation(N, image=data, image_mime=p.config.image.mime)
        assert p.propose(TASK, obs, FeedbackMemory()).error is None
        (part,) = [q for q in srv.requests[0]["json"]["messages"][1]["content"]
                   if q["type"] == "image_url"]  # fmt: skip
    url = part["image_url"]["url"]
    assert url.startswith(f"data:{mime};base64,")
    raw = base64.b64decode(url.split(",", 1)[1])
    assert raw[:4] == (b"\x89PNG" if mime == "image/png" else raw[:4]) and (
        mime == "image/png" or raw[:2] == b"\xff\xd8"
    )
    img = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_COLOR)
    assert (img.shape[1], img.shape[0]) == size


def test_proposers_without_an_image_profile_keep_perception_render():
    from get_jax.perception.panorama import RenderConfig
    from get_jax.search.get import vlm_render_config

    default = RenderConfig()
    assert vlm_render_config(object(), default) is default
