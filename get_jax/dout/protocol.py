"""The Proposer protocol, its reply, and the bounded feedback memory shared by all proposers.

One interface: ``propose(task, observation, memory, deadline=None) -> ProposerReply``. A reply
carries the raw text, the parse result (filled in by the decision loop's mandatory check), usage
(prompt and completion tokens), latency, cost, the number of model calls it took and, when the
call failed, a fault code (``ProposerReply.error``) so the loop can fall back with a reason.
"""

from __future__ import annotations

import collections
import dataclasses
from typing import Any, Protocol, runtime_checkable

import numpy as np

from get_jax.dout.criteria import ParseResult

# Fault codes a proposer may report in ProposerReply.error.
TIMEOUT = "timeout"
RATE_LIMITED = "rate_limited"
SERVER_ERROR = "server_error"
BAD_REQUEST = "bad_request"
AUTH = "auth"
CONNECTION = "connection"
INVALID_BODY = "invalid_body"
EMPTY_CHOICES = "empty_choices"
NO_CONTENT = "no_content"
TRUNCATED = "truncated"
REFUSAL = "refusal"
TOO_LONG = "too_long"
BUDGET_EXHAUSTED = "budget_exhausted"
CLIENT_ERROR = "client_error"
PROPOSER_EXCEPTION = "proposer_exception"
# Faults where the reply still has text the mandatory check should judge (with feedback).
TEXT_FAULTS = (TRUNCATED, TOO_LONG)


@dataclasses.dataclass(frozen=True)
class Task:
    """What to search for. ``target`` keys the simulated proposer's relevance table."""

    target: str  # e.g. "vehicle", "classroom"
    description: str  # e.g. "Find the target vehicle." (goes into the prompt)
    instance: str | None = None  # e.g. "A-105"; the simulated proposer may use a prefix ("A")


@dataclasses.dataclass(frozen=True)
class ProposerObservation:
    """What a proposer sees of one decision (host data, NumPy / bytes)."""

    num_segments: int  # N
    image: bytes | None = None  # panorama with segment labels, encoded (for VLM proposers)
    image_mime: str = "image/jpeg"
    class_histogram: np.ndarray | None = None  # (N, K) float32, pixel fraction of class k in D_i
    class_names: tuple[str, ...] = ()  # K names, index = class label
    # (N, K) float32: rows of the image a VLM is sent that class k spans in D_i (its apparent
    # height; the simulated proposer reads a sign's text only when it is tall enough)
    class_rows_px: np.ndarray | None = None
    obstacle_distance_m: np.ndarray | None = None  # (N,) float32, d_i; simulated sees it noisily
    decision_id: int = 0  # running index of the decision (for feedback bookkeeping)


@dataclasses.dataclass(frozen=True)
class Usage:
    prompt_tokens: int = 0
    completion_tokens: int = 0

    def __add__(self, other: Usage) -> Usage:
        return Usage(
            self.prompt_tokens + other.prompt_tokens,
            self.completion_tokens + other.completion_tokens,
        )


@dataclasses.dataclass(frozen=True)
class ProposerReply:
    """One proposer answer (after the proposer's own transport retries)."""

    text: str | None  # raw reply text (None when no usable text came back)
    usage: Usage = Usage()
    latency_ms: float = 0.0  # wall time of the propose() call
    cost_usd: float = 0.0
    calls: int = 1  # model calls made (HTTP attempts for a real client)
    error: str | None = None  # a fault code above, or None
    error_detail: str = ""  # human-readable detail of the fault
    finish_reason: str | None = None
    model: str = ""
    prompt_version: str = ""
    prompt_key: str = ""  # sha256 of the request (prompt text + image), see prompts.request_key
    parsed: ParseResult | None = None  # filled in by the decision loop's mandatory check

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["parsed"] = self.parsed.to_dict() if self.parsed is not None else None
        return d

    @staticmethod
    def from_dict(d: dict[str, Any]) -> ProposerReply:
        d = dict(d)
        d.pop("parsed", None)
        d["usage"] = Usage(**d.get("usage", {}))
        fields = {f.name for f in dataclasses.fields(ProposerReply)}
        return ProposerReply(**{k: v for k, v in d.items() if k in fields})


class ProposerFatal(Exception):
    """Raised by a proposer for errors the decision loop must not swallow (e.g. a replayed run
    that diverged from its cassette)."""


@runtime_checkable
class Proposer(Protocol):
    """Anything that ranks the segments of a decision."""

    name: str

    def propose(
        self,
        task: Task,
        observation: ProposerObservation,
        memory: FeedbackMemory,
        deadline: float | None = None,
    ) -> ProposerReply:
        """One answer. ``deadline`` is a ``time.monotonic()`` instant the call must not pass."""
        ...


@dataclasses.dataclass(frozen=True)
class EvaluatorFeedback:
    """What the Evaluator returned for one decision (sent back with the next request)."""

    decision_id: int
    proposed: tuple[int, ...] | None  # D the Proposer gave (None when it failed)
    ranking: tuple[int, ...]  # D*
    sorted_scores: tuple[float | None, ...]  # C* (None for an invalid segment)


class FeedbackMemory:
    """Bounded memory: the last ``k`` Evaluator rankings and the last ``m`` mandatory messages."""

    def __init__(self, max_evaluations: int = 3, max_mandatory: int = 3):
        if max_evaluations < 0 or max_mandatory < 0:
            raise ValueError("memory sizes must be >= 0")
        self.evaluations: collections.deque[EvaluatorFeedback] = collections.deque(
            maxlen=max_evaluations
        )
        self.mandatory: collections.deque[str] = collections.deque(maxlen=max_mandatory)

    def add_evaluation(self, fb: EvaluatorFeedback) -> None:
        self.evaluations.append(fb)

    def add_mandatory(self, message: str) -> None:
        self.mandatory.append(message)

    def clear_mandatory(self) -> None:
        self.mandatory.clear()

    def snapshot(self) -> dict[str, Any]:
        return {
            "evaluations": [dataclasses.asdict(e) for e in self.evaluations],
            "mandatory": list(self.mandatory),
        }
