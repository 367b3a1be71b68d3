"""Record and replay any proposer's replies (a cassette: JSONL keyed by the request hash).

A cassette line is ``{"key": <sha256>, "n": <occurrence>, "reply": ProposerReply.to_dict()}``.
The key is :func:`prompts.request_key` of the prompt this proposer's template builds (task,
segments, feedback memory) and of what the proposer sees (the encoded image, or for proposers
without an image the class histogram and distance arrays); ``n`` counts repeats of the same key,
so a run that asks the same thing twice replays both answers in order. A run made with a real
model can thus be rerun exactly offline.

``mode="record"`` forwards to ``inner`` and rewrites the cassette atomically after each reply;
``mode="replay"`` answers from the cassette only. A request missing from the cassette raises
:class:`CassetteMiss` (``on_miss="error"``) or returns a fault reply (``on_miss="fallback"``,
code ``cassette_miss``) so the loop falls back.
"""

from __future__ import annotations

import collections
import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from get_jax.dout.prompts import PromptTemplate, build_prompt, request_key
from get_jax.dout.protocol import (
    FeedbackMemory,
    Proposer,
    ProposerFatal,
    ProposerObservation,
    ProposerReply,
    Task,
)
from get_jax.io import atomic_write_text

CASSETTE_MISS = "cassette_miss"


class CassetteMiss(ProposerFatal, KeyError):
    """The replayed run asked something the cassette does not hold."""


def observation_bytes(obs: ProposerObservation) -> bytes:
    """What the proposer sees, as bytes (the image, else the arrays)."""
    if obs.image is not None:
        return obs.image
    h = hashlib.sha256()
    for a in (obs.class_histogram, obs.obstacle_distance_m):
        if a is not None:
            arr = np.ascontiguousarray(np.asarray(a, np.float32))
            h.update(str(arr.shape).encode())
            h.update(arr.tobytes())
    h.update(json.dumps(list(obs.class_names)).encode())
    return h.digest()


class ReplayProposer:
    """See the module docstring."""

    def __init__(
        self,
        cassette: str | os.PathLike[str],
        mode: str = "replay",
        inner: Proposer | None = None,
        template: PromptTemplate | None = None,
        on_miss: str = "error",
        name: str | None = None,
    ):
        if mode not in ("replay", "record"):
            raise ValueError(f"mode must be 'replay' or 'record', got {mode!r}")
        if on_miss not in ("error", "fallback"):
            raise ValueError(f"on_miss must be 'error' or 'fallback', got {on_miss!r}")
        if mode == "record" and inner is None:
            raise ValueError("mode='record' needs an inner proposer to record")
        self.path = Path(cassette)
        self.mode = mode
        self.inner = inner
        self.on_miss = on_miss
        self.template = template or getattr(inner, "template", None) or PromptTemplate.load()
        self.name = name or (f"replay({getattr(inner, 'name', '?')})" if inner else "replay")
        self._lines: list[str] = []
        self._replies: dict[tuple[str, int], dict[str, Any]] = {}
        self._seen: collections.Counter[str] = collections.Counter()
        if mode == "replay":
            self._load()

    def _load(self) -> None:
        if not self.path.is_file():
            raise FileNotFoundError(f"cassette {self.path} does not exist")
        for no, line in enumerate(self.path.read_text(encoding="utf-8").splitlines(), 1):
            if not line.strip():
                continue
            try:
                rec = json.loads(line)
                self._replies[(str(rec["key"]), int(rec["n"]))] = dict(rec["reply"])
            except (ValueError, KeyError, TypeError) as e:
                raise ValueError(
                    f"cassette {self.path} line {no} is not a cassette record: {e}"
                ) from e

    def key(self, task: Task, observation: ProposerObservation, memory: FeedbackMemory) -> str:
        prompt = build_prompt(self.template, task, observation.num_segments, memory)
        return request_key(prompt, observation_bytes(observation))

    def propose(
        self,
        task: Task,
        observation: ProposerObservation,
        memory: FeedbackMemory,
        deadline: float | None = None,
    ) -> ProposerReply:
        key = self.key(task, observation, memory)
        n = self._seen[key]
        self._seen[key] += 1
        if self.mode == "record":
            assert self.inner is not None
            reply = self.inner.propose(task, observation, memory, deadline=deadline)
            d = reply.to_dict()
            d.pop("parsed", None)
            self._lines.append(json.dumps({"key": key, "n": n, "reply": d}, ensure_ascii=False))
            atomic_write_text(self.path, "\n".join(self._lines) + "\n")
            return reply
        rec = self._replies.get((key, n))
        if rec is None:
            if self.on_miss == "error":
                raise CassetteMiss(
                    f"cassette {self.path} has no reply for request {key[:12]} (occurrence {n}); "
                    f"the run diverged from the recorded one"
                )
            return ProposerReply(
                text=None, calls=0, error=CASSETTE_MISS, error_detail=f"no reply for {key[:12]}"
            )
        return ProposerReply.from_dict(rec)
