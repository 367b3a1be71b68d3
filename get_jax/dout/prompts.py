"""Prompt building for the DoUT Proposer: templates from config, feedback memory, the image.

Templates live in ``configs/proposer/prompt/*.yaml`` (``$name`` placeholders, ``string.Template``)
and carry a ``version`` string that is recorded with every decision. The user prompt carries the
task, what the segments are and how they relate to the heading, the required format
``{D5; D4; ...}``, and the feedback memory (the last k Evaluator rankings with scores and the
mandatory-criteria messages).
"""

from __future__ import annotations

import base64
import dataclasses
import hashlib
import json
import string
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from get_jax.dout.criteria import expected_format, format_propositions
from get_jax.dout.protocol import FeedbackMemory, ProposerObservation, Task

CONFIG_DIR = Path(__file__).resolve().parents[2] / "configs" / "proposer" / "prompt"


@dataclasses.dataclass(frozen=True)
class PromptTemplate:
    """A versioned DoUT prompt template (fields as in ``configs/proposer/prompt/dout_v1.yaml``)."""

    version: str
    system: str
    user: str
    feedback_header: str
    feedback_entry: str
    mandatory_header: str
    mandatory_entry: str

    @staticmethod
    def from_config(cfg: Mapping[str, Any]) -> PromptTemplate:
        names = [f.name for f in dataclasses.fields(PromptTemplate)]
        missing = [k for k in names if k not in cfg]
        if missing:
            raise ValueError(f"prompt template is missing keys {missing}")
        t = PromptTemplate(**{k: str(cfg[k]) for k in names})
        t.check()
        return t

    @staticmethod
    def load(name_or_path: str | Path = "dout_v1") -> PromptTemplate:
        """Load a template by name (``configs/proposer/prompt/<name>.yaml``) or path."""
        from omegaconf import OmegaConf

        p = Path(name_or_path)
        if not p.suffix:
            p = CONFIG_DIR / f"{name_or_path}.yaml"
        return PromptTemplate.from_config(OmegaConf.to_container(OmegaConf.load(p), resolve=True))

    def check(self) -> None:
        """Refuse templates with unknown placeholders (fails at load, not mid-run)."""
        allowed = {
            "user": {"task", "num_segments", "last", "center", "example", "feedback"},
            "feedback_entry": {"decision", "proposed", "ranking", "scores"},
            "mandatory_entry": {"message"},
            "system": {"num_segments"},
            "feedback_header": set(),
            "mandatory_header": set(),
        }
        for field, names in allowed.items():
            text = getattr(self, field)
            for m in string.Template.pattern.finditer(text):
                name = m.group("named") or m.group("braced")
                if name is not None and name not in names:
                    raise ValueError(
                        f"prompt template {self.version!r} field {field!r} uses unknown "
                        f"placeholder ${name}; allowed: {sorted(names)}"
                    )


@dataclasses.dataclass(frozen=True)
class Prompt:
    """A built prompt (text only; the image travels beside it)."""

    version: str
    system: str
    user: str


def _scores_text(scores: tuple[float | None, ...]) -> str:
    return "[" + ", ".join("n/a" if s is None else f"{s:.2f}" for s in scores) + "]"


def format_feedback(template: PromptTemplate, memory: FeedbackMemory) -> str:
    """The feedback block of the user prompt (empty when the memory is empty)."""
    parts: list[str] = []
    if memory.evaluations:
        parts.append(template.feedback_header)
        for e in memory.evaluations:
            parts.append(
                string.Template(template.feedback_entry).substitute(
                    decision=e.decision_id,
                    proposed=format_propositions(e.proposed) if e.proposed else "no valid list",
                    ranking=format_propositions(e.ranking),
                    scores=_scores_text(e.sorted_scores),
                )
            )
    if memory.mandatory:
        parts.append(template.mandatory_header)
        for m in memory.mandatory:
            parts.append(string.Template(template.mandatory_entry).substitute(message=m))
    return "\n".join(parts)


def build_prompt(
    template: PromptTemplate, task: Task, num_segments: int, memory: FeedbackMemory
) -> Prompt:
    """Fill the template for one request."""
    if num_segments < 1 or num_segments % 2 == 0:
        raise ValueError(f"num_segments must be odd and positive, got {num_segments}")
    desc = task.description
    user = string.Template(template.user).substitute(
        task=desc,
        num_segments=num_segments,
        last=num_segments - 1,
        center=(num_segments - 1) // 2,
        example=expected_format(num_segments),
        feedback=format_feedback(template, memory),
    )
    system = string.Template(template.system).substitute(num_segments=num_segments)
    return Prompt(version=template.version, system=system, user=user.rstrip())


def request_key(prompt: Prompt, image: bytes | None) -> str:
    """sha256 of what is sent (version, system, user text, image bytes): the cassette key."""
    h = hashlib.sha256()
    h.update(json.dumps([prompt.version, prompt.system, prompt.user], ensure_ascii=False).encode())
    h.update(hashlib.sha256(image or b"").digest())
    return h.hexdigest()


def image_data_url(image: bytes, mime: str) -> str:
    """``data:<mime>;base64,...`` for an ``image_url`` content part."""
    return f"data:{mime};base64,{base64.b64encode(image).decode('ascii')}"


@dataclasses.dataclass(frozen=True)
class ImageConfig:
    """How the panorama is encoded for the VLM (``image:`` in a proposer profile)."""

    width: int = 1024  # output width, pixels
    height: int = 512  # output height, pixels
    format: str = "jpeg"  # "jpeg" | "png"
    quality: int = 85  # JPEG quality 1..100
    detail: str = "auto"  # OpenAI image detail: "low" | "high" | "auto"

    @property
    def mime(self) -> str:
        return "image/png" if self.format.lower() == "png" else "image/jpeg"


def encode_panorama(rgb: Any, panorama_spec: Any, image: ImageConfig) -> bytes:
    """The labelled panorama for the VLM, via ``perception.render.render_for_vlm`` (lazy import).

    ``rgb`` (H, W, 3) uint8 equirectangular, heading at the centre column; segment borders and
    D_i labels are drawn by the perception module.
    """
    from get_jax.perception.render import render_for_vlm  # owned by the perception module

    return render_for_vlm(
        rgb, panorama_spec, image.width, image.height, image.format, image.quality
    )


def observation_from_panorama(
    panorama_spec: Any,
    rgb: Any,
    mask: Any,
    class_names: tuple[str, ...],
    obstacle_distance_m: Any,
    image: ImageConfig | None = None,
    decision_id: int = 0,
    elevation_band_rad: tuple[float, float] | None = None,
) -> ProposerObservation:
    """Build a :class:`ProposerObservation` from one panorama with the perception module's
    kernels (never recomputed here): the class histogram per segment
    (``panorama.segment_class_histogram``, (N, K)) and, when ``image`` is given, the labelled
    image (``render.render_for_vlm``). ``obstacle_distance_m`` (N,) is
    ``panorama.segment_obstacle_distance`` of the current scan.
    """
    import numpy as np

    from get_jax.perception.panorama import segment_class_histogram

    hist = np.asarray(
        segment_class_histogram(
            panorama_spec, mask, n_classes=len(class_names), elevation_band_rad=elevation_band_rad
        ),
        np.float32,
    )
    data = encode_panorama(rgb, panorama_spec, image) if image is not None else None
    return ProposerObservation(
        num_segments=int(panorama_spec.n_segments),
        image=data,
        image_mime=image.mime if image is not None else "image/jpeg",
        class_histogram=hist,
        class_names=tuple(class_names),
        obstacle_distance_m=np.asarray(obstacle_distance_m, np.float32),
        decision_id=decision_id,
    )
