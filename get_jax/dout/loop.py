"""The DoUT decision loop: propose -> mandatory check (retry with feedback) -> advisory scoring ->
ranking -> feedback (paper Sec. "Diagram of Unified Thought", appendix "Criteria Design Details").

:func:`dout_decide` never stalls or crashes on a Proposer fault: a transport fault the Proposer
could not retry away, an exhausted time budget, or ``max_mandatory_retries`` violated replies all
end in the documented fallback: the Evaluator ranks :func:`criteria.default_order` (heading
first, then outward), and the record says why (``fallback_reason``). An exception raised by the
proposer is such a fault too (``proposer_error:proposer_exception``), except
:class:`protocol.ProposerFatal` (e.g. a replay that diverged from its cassette), which
propagates. Bad *sensor* inputs (NaN) are the Evaluator's business (its ``nan_policy``).

Records are plain dicts (``DecisionRecord.to_dict()``), JSON-serialisable; the shell writes them
as JSONL, the kernels never do.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from get_jax.dout.advisory import AdvisoryInputs
from get_jax.dout.criteria import default_order, parse_propositions
from get_jax.dout.evaluator import Evaluation, Evaluator
from get_jax.dout.metrics import cosine_similarity, kendall_tau
from get_jax.dout.protocol import (
    BUDGET_EXHAUSTED,
    PROPOSER_EXCEPTION,
    TEXT_FAULTS,
    EvaluatorFeedback,
    FeedbackMemory,
    Proposer,
    ProposerFatal,
    ProposerObservation,
    ProposerReply,
    Task,
)


@dataclasses.dataclass(frozen=True)
class LoopConfig:
    """Bounds of one decision."""

    max_mandatory_retries: int = 3  # re-asks after a mandatory violation (so at most 1+this calls)
    decision_budget_s: float | None = None  # wall-time budget of all proposer calls; None: none
    max_reply_chars: int = 8000  # longer replies are an anomaly
    catch_proposer_exceptions: bool = True  # a proposer exception -> fallback (ProposerFatal: no)

    @staticmethod
    def from_config(cfg: Mapping[str, Any]) -> LoopConfig:
        names = {f.name for f in dataclasses.fields(LoopConfig)}
        return LoopConfig(**{k: v for k, v in cfg.items() if k in names})


@dataclasses.dataclass
class DecisionRecord:
    """Everything about one decision (JSON-serialisable through :meth:`to_dict`)."""

    decision_id: int
    task: str
    proposer: str
    prompt_version: str
    attempts: list[dict[str, Any]]  # one ProposerReply.to_dict() per proposer call (with parse)
    retries: int  # mandatory re-asks made
    propositions: list[int] | None  # the accepted D (None on fallback)
    used_order: list[int]  # the list the Evaluator scored (D, or the default order)
    fallback_reason: str | None
    evaluation: dict[str, Any]  # Evaluation.to_dict(): D*, C*, per-segment terms
    ranking: list[int]  # D*
    sorted_scores: list[float | None]  # C*
    cosine_similarity: float | None  # between accepted D and D* (None on fallback)
    kendall_tau: float | None
    calls: int  # model calls in this decision
    prompt_tokens: int
    completion_tokens: int
    cost_usd: float
    proposer_latency_ms: float
    evaluator_latency_ms: float
    latency_ms: float

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class DecisionResult:
    ranking: np.ndarray  # (N,) int64, D*
    sorted_scores: np.ndarray  # (N,) float64, C*
    evaluation: Evaluation
    record: DecisionRecord


def dout_decide(
    proposer: Proposer,
    evaluator: Evaluator,
    task: Task,
    observation: ProposerObservation,
    segments: AdvisoryInputs,
    memory: FeedbackMemory,
    config: LoopConfig = LoopConfig(),
) -> DecisionResult:
    """One DoUT decision. Returns D*, C* and the full :class:`DecisionRecord`.

    ``segments``: the decision's advisory inputs other than the Proposer's order (the map
    stack's d_i, S_cover, S_overlap, theta_i and the previous heading theta_(t-1);
    ``dout.segment_inputs``), checked against the Evaluator's criteria table.

    The memory is updated in place: mandatory messages while retrying (cleared once a reply
    passes), then the Evaluator's D* and C* for the next request.
    """
    n = evaluator.spec.num_segments
    if observation.num_segments != n:
        raise ValueError(f"observation has {observation.num_segments} segments, evaluator {n}")
    t_start = time.perf_counter()
    deadline = (
        time.monotonic() + config.decision_budget_s
        if config.decision_budget_s is not None
        else None
    )
    attempts: list[ProposerReply] = []
    accepted: tuple[int, ...] | None = None
    fallback: str | None = None
    retries = 0
    for attempt in range(config.max_mandatory_retries + 1):
        if deadline is not None and time.monotonic() >= deadline:
            fallback = BUDGET_EXHAUSTED
            break
        try:
            reply = proposer.propose(task, observation, memory, deadline=deadline)
        except ProposerFatal:
            raise
        except Exception as e:  # a broken proposer must not stop the robot
            if not config.catch_proposer_exceptions:
                raise
            reply = ProposerReply(
                text=None,
                calls=0,
                error=PROPOSER_EXCEPTION,
                error_detail=f"{type(e).__name__}: {str(e)[:200]}",
            )
        if reply.error is not None and reply.error not in TEXT_FAULTS:
            attempts.append(reply)
            fallback = f"proposer_error:{reply.error}"
            break
        parsed = parse_propositions(reply.text, n, config.max_reply_chars)
        attempts.append(dataclasses.replace(reply, parsed=parsed))
        if parsed.ok:
            accepted = parsed.propositions
            memory.clear_mandatory()
            break
        memory.add_mandatory(parsed.feedback)
        if attempt < config.max_mandatory_retries:
            retries += 1
        else:
            fallback = "mandatory_retries_exhausted:" + ",".join(parsed.kinds)
    used = accepted if accepted is not None else default_order(n)

    t_eval = time.perf_counter()
    inputs = evaluator.make_inputs(used, segments)
    ev = evaluator.evaluate(inputs)
    evaluator_ms = (time.perf_counter() - t_eval) * 1e3

    ranking = tuple(int(i) for i in ev.ranking)
    c_star = tuple(None if not np.isfinite(s) else float(s) for s in ev.sorted_scores)
    memory.add_evaluation(EvaluatorFeedback(observation.decision_id, accepted, ranking, c_star))

    usage_p = sum(a.usage.prompt_tokens for a in attempts)
    usage_c = sum(a.usage.completion_tokens for a in attempts)
    record = DecisionRecord(
        decision_id=observation.decision_id,
        task=task.description,
        proposer=getattr(proposer, "name", type(proposer).__name__),
        prompt_version=attempts[0].prompt_version if attempts else "",
        attempts=[a.to_dict() for a in attempts],
        retries=retries,
        propositions=list(accepted) if accepted is not None else None,
        used_order=list(used),
        fallback_reason=fallback,
        evaluation=ev.to_dict(),
        ranking=list(ranking),
        sorted_scores=list(c_star),
        cosine_similarity=cosine_similarity(accepted, ranking) if accepted else None,
        kendall_tau=kendall_tau(accepted, ranking) if accepted else None,
        calls=sum(a.calls for a in attempts),
        prompt_tokens=int(usage_p),
        completion_tokens=int(usage_c),
        cost_usd=float(sum(a.cost_usd for a in attempts)),
        proposer_latency_ms=float(sum(a.latency_ms for a in attempts)),
        evaluator_latency_ms=evaluator_ms,
        latency_ms=(time.perf_counter() - t_start) * 1e3,
    )
    return DecisionResult(ev.ranking, ev.sorted_scores, ev, record)
