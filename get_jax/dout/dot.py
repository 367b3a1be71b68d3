"""The DoT baseline (Diagram of Thought, after Zhang et al. 2024; paper appendix "Comparison
between DoUT and DoT"): Proposer, Critic and Summarizer as separate, sequential model calls.

One DoT cycle (:func:`dot_decide`)::

    Proposer proposes D                                   1 call (+ re-asks on a format error)
    repeat up to max_critic_rounds:
        Critic critiques D (no map access)                1 call
        Proposer refines D given the critique (or          1 call
        verifies it when the Critic found it valid)
        stop when the Critic found it valid
    Summarizer gives the final list                       1 call (+ re-asks on a format error)

so a converged cycle (the Critic accepts at once) costs 4 calls, and every rejection 2 more;
DoUT needs 1 once converged. The Critic sees only what the Proposer sees (the panorama), never
the maps (the Evaluator's d_i, S_cover, S_overlap): DoT has no structured feedback, so its
Proposer learns the criteria only from the Critic's free-text critique.

Roles are a protocol (:class:`DoTRoles`): :class:`SimulatedDoTRoles` for offline experiments
(built on :class:`simulated.SimulatedProposer`), :class:`ChatDoTRoles` for a real model through
an :class:`openai_client.OpenAIProposer` (templates ``configs/proposer/prompt/dot_v1.yaml``).
"""

from __future__ import annotations

import dataclasses
import re
import string
import time
from typing import Any, Protocol

import numpy as np

from get_jax.dout.criteria import (
    default_order,
    expected_format,
    format_propositions,
    parse_propositions,
)
from get_jax.dout.metrics import kendall_tau
from get_jax.dout.protocol import ProposerObservation, ProposerReply, Task, Usage
from get_jax.dout.simulated import SimulatedProposer, SimulatedProposerConfig


@dataclasses.dataclass(frozen=True)
class Critique:
    valid: bool
    text: str
    reply: ProposerReply


class DoTRoles(Protocol):
    """The three DoT roles. Every method is one model call."""

    name: str

    def propose(
        self, task: Task, obs: ProposerObservation, format_feedback: str | None
    ) -> ProposerReply: ...

    def critique(
        self, task: Task, obs: ProposerObservation, proposal: tuple[int, ...]
    ) -> Critique: ...

    def refine(
        self, task: Task, obs: ProposerObservation, proposal: tuple[int, ...], critique: Critique
    ) -> ProposerReply: ...

    def summarize(
        self,
        task: Task,
        obs: ProposerObservation,
        proposal: tuple[int, ...],
        critique: Critique | None,
        format_feedback: str | None,
    ) -> ProposerReply: ...


@dataclasses.dataclass(frozen=True)
class DoTConfig:
    max_critic_rounds: int = 3  # critique/refine rounds per cycle
    max_mandatory_retries: int = 3  # re-asks of the Proposer or Summarizer on a format error
    max_reply_chars: int = 8000


@dataclasses.dataclass
class DoTRecord:
    """One DoT decision (JSON-serialisable through :meth:`to_dict`)."""

    decision_id: int
    calls: int  # model calls in this cycle
    calls_by_role: dict[str, int]
    critic_rounds: int
    critic_accepted: bool
    format_retries: int
    propositions: list[int]  # the final list (the Summarizer's, else the last valid proposal)
    fallback_reason: str | None
    prompt_tokens: int
    completion_tokens: int
    cost_usd: float
    latency_ms: float
    replies: list[dict[str, Any]]

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def dot_decide(
    roles: DoTRoles,
    task: Task,
    observation: ProposerObservation,
    config: DoTConfig = DoTConfig(),
) -> DoTRecord:
    """One DoT cycle; never raises on model faults (falls back to the last valid list)."""
    n = observation.num_segments
    t0 = time.perf_counter()
    by_role = {"proposer": 0, "critic": 0, "summarizer": 0}
    replies: list[ProposerReply] = []
    fallback: str | None = None
    format_retries = 0

    def ask(role: str, call: Any) -> tuple[tuple[int, ...] | None, ProposerReply]:
        nonlocal format_retries
        feedback: str | None = None
        for attempt in range(config.max_mandatory_retries + 1):
            reply = call(feedback)
            by_role[role] += reply.calls
            parsed = parse_propositions(reply.text, n, config.max_reply_chars)
            replies.append(dataclasses.replace(reply, parsed=parsed))
            if parsed.ok:
                return parsed.propositions, reply
            if reply.error is not None and reply.text is None:
                return None, reply
            feedback = parsed.feedback
            if attempt < config.max_mandatory_retries:
                format_retries += 1
        return None, reply

    proposal, _ = ask("proposer", lambda fb: roles.propose(task, observation, fb))
    if proposal is None:
        fallback = "proposer_failed"
        proposal = default_order(n)
    crit: Critique | None = None
    rounds = 0
    for _ in range(config.max_critic_rounds):
        rounds += 1
        crit = roles.critique(task, observation, proposal)
        by_role["critic"] += crit.reply.calls
        replies.append(crit.reply)
        c, prev = crit, proposal
        refined, _ = ask(
            "proposer", lambda fb, c=c, prev=prev: roles.refine(task, observation, prev, c)
        )
        if refined is not None:
            proposal = refined
        if crit.valid:
            break
    final, _ = ask(
        "summarizer",
        lambda fb: roles.summarize(task, observation, proposal, crit, fb),
    )
    if final is None:
        fallback = fallback or "summarizer_failed"
        final = proposal
    return DoTRecord(
        decision_id=observation.decision_id,
        calls=sum(by_role.values()),
        calls_by_role=by_role,
        critic_rounds=rounds,
        critic_accepted=bool(crit is not None and crit.valid),
        format_retries=format_retries,
        propositions=list(final),
        fallback_reason=fallback,
        prompt_tokens=sum(r.usage.prompt_tokens for r in replies),
        completion_tokens=sum(r.usage.completion_tokens for r in replies),
        cost_usd=float(sum(r.cost_usd for r in replies)),
        latency_ms=(time.perf_counter() - t0) * 1e3,
        replies=[r.to_dict() for r in replies],
    )


# ---------------------------------------------------------------------------------------------
# Simulated roles


@dataclasses.dataclass(frozen=True)
class SimulatedDoTConfig:
    """Simulated DoT roles. The Proposer is a :class:`SimulatedProposer` (its own in-context
    learning off: DoT has no Evaluator feedback); it learns from the Critic's rejections with
    ``critique_learning_rate`` toward the Critic's ranking."""

    proposer: SimulatedProposerConfig = SimulatedProposerConfig(learning=False)
    critique_learning_rate: float = 0.3  # step per rejection (free text: weak, noisy signal)
    format_learning: float = 0.85  # error-rate factor per format re-ask (unstructured feedback)
    critic_weights: tuple[float, float, float] = (2.5, 4.0, 1.5)  # order, nearness, turn
    critic_noise: float = 0.6  # the Critic's own perception noise (score units)
    accept_tau: float = 0.85  # the Critic accepts when Kendall tau(D, its ranking) >= this


class SimulatedDoTRoles:
    """Offline DoT roles; deterministic given the proposer seed."""

    def __init__(self, config: SimulatedDoTConfig = SimulatedDoTConfig(), name: str = "dot-sim"):
        self.config = config
        self.name = name
        self.proposer = SimulatedProposer(config.proposer, name=name)
        self.rng = self.proposer.rng
        self._z: np.ndarray | None = None
        self.updates = 0

    def _reply(self, text: str, t0: float) -> ProposerReply:
        return ProposerReply(
            text=text,
            usage=Usage(300, max(1, len(text) // 4)),
            latency_ms=(time.perf_counter() - t0) * 1e3,
            calls=1,
            model=self.name,
            prompt_version="dot-v1",
        )

    def _listing(self, order: list[int]) -> str:
        p = self.proposer
        if self.rng.random() < p.format_error_rate and p.config.error_kinds:
            kinds = p.config.error_kinds
            return p._corrupt(order, kinds[int(self.rng.integers(len(kinds)))])
        return format_propositions(order)

    def _rank(self) -> list[int]:
        assert self._z is not None
        n = self._z.shape[0]
        s = self._z @ self.proposer.weights + self.proposer.config.score_noise * self.rng.normal(
            size=n
        )
        return [int(i) for i in np.lexsort((np.arange(n), s))]

    def propose(
        self, task: Task, obs: ProposerObservation, format_feedback: str | None
    ) -> ProposerReply:
        t0 = time.perf_counter()
        if format_feedback:
            self.proposer.format_error_rate *= self.config.format_learning
        self._z = self.proposer.features(task, obs)
        return self._reply(f"Proposal: {self._listing(self._rank())}", t0)

    def _critic_ranking(self, proposal: tuple[int, ...]) -> list[int]:
        assert self._z is not None
        n = len(proposal)
        order = np.empty(n)
        order[np.asarray(proposal)] = np.arange(n)
        w = self.config.critic_weights
        c = (
            w[0] * order
            + w[1] * self._z[:, 1]
            + w[2] * self._z[:, 2]
            + self.config.critic_noise * self.rng.normal(size=n)
        )
        return [int(i) for i in np.lexsort((order, c))]

    def critique(self, task: Task, obs: ProposerObservation, proposal: tuple[int, ...]) -> Critique:
        t0 = time.perf_counter()
        if self._z is None:
            self._z = self.proposer.features(task, obs)
        mine = self._critic_ranking(proposal)
        tau = kendall_tau(list(proposal), mine)
        if tau >= self.config.accept_tau:
            return Critique(True, "VALID", self._reply("VALID", t0))
        pos_p = {s: k for k, s in enumerate(proposal)}
        pos_c = {s: k for k, s in enumerate(mine)}
        worst = max(proposal, key=lambda s: pos_c[s] - pos_p[s])
        text = (
            f"INVALID: D{worst} should come later (obstacles or a sharp turn); "
            f"better {format_propositions(mine)}"
        )
        crit = Critique(False, text, self._reply(text, t0))
        self._learn(proposal, mine)
        return crit

    def _learn(self, proposal: tuple[int, ...], target: list[int]) -> None:
        assert self._z is not None
        z = self._z
        n = len(proposal)
        pos_p, pos_t = np.empty(n), np.empty(n)
        pos_p[np.asarray(proposal)] = np.arange(n)
        pos_t[np.asarray(target)] = np.arange(n)
        delta = (pos_t - pos_p) / max(1.0, float(np.std(np.arange(n))))
        step = self.config.critique_learning_rate * (z.T @ delta) / (float((z * z).sum()) + 1e-9)
        step[0] = 0.0
        self.proposer.weights = self.proposer.weights + step
        self.updates += 1

    def refine(
        self, task: Task, obs: ProposerObservation, proposal: tuple[int, ...], critique: Critique
    ) -> ProposerReply:
        t0 = time.perf_counter()
        if critique.valid:
            return self._reply(f"Verified: {format_propositions(proposal)}", t0)
        return self._reply(f"Refined: {self._listing(self._rank())}", t0)

    def summarize(
        self,
        task: Task,
        obs: ProposerObservation,
        proposal: tuple[int, ...],
        critique: Critique | None,
        format_feedback: str | None,
    ) -> ProposerReply:
        t0 = time.perf_counter()
        if format_feedback:
            self.proposer.format_error_rate *= self.config.format_learning
        self._z = None
        return self._reply(f"Final: {self._listing(list(proposal))}", t0)


# ---------------------------------------------------------------------------------------------
# Roles played by a real model


class ChatDoTRoles:
    """DoT roles through an OpenAI-compatible client (``client.chat(messages, deadline)``).

    Templates: ``proposer``, ``critic``, ``summarizer`` of ``configs/proposer/prompt/dot_v1.yaml``
    (``$task``, ``$num_segments``, ``$last``, ``$center``, ``$example``, ``$proposed``,
    ``$critique``). The Critic is valid when its reply holds the word ``VALID`` (not
    ``INVALID``).
    """

    def __init__(self, client: Any, template: str = "dot_v1", name: str | None = None):
        from omegaconf import OmegaConf

        from get_jax.dout.prompts import CONFIG_DIR

        self.client = client
        cfg = OmegaConf.to_container(OmegaConf.load(CONFIG_DIR / f"{template}.yaml"), resolve=True)
        self.version = str(cfg["version"])
        self.templates = {k: str(cfg[k]) for k in ("proposer", "critic", "summarizer")}
        self.name = name or f"dot({getattr(client, 'name', '?')})"

    def _fill(self, role: str, task: Task, n: int, **kw: str) -> str:
        return string.Template(self.templates[role]).safe_substitute(
            task=task.description,
            num_segments=n,
            last=n - 1,
            center=(n - 1) // 2,
            example=expected_format(n),
            **kw,
        )

    def _ask(self, text: str, obs: ProposerObservation) -> ProposerReply:
        from get_jax.dout.prompts import image_data_url

        parts: list[dict[str, Any]] = [{"type": "text", "text": text}]
        if obs.image is not None:
            url = image_data_url(obs.image, obs.image_mime)
            parts.append({"type": "image_url", "image_url": {"url": url}})
        reply = self.client.chat([{"role": "user", "content": parts}])
        return dataclasses.replace(reply, prompt_version=self.version)

    def propose(
        self, task: Task, obs: ProposerObservation, format_feedback: str | None
    ) -> ProposerReply:
        crit = f"Fix this: {format_feedback}" if format_feedback else ""
        return self._ask(self._fill("proposer", task, obs.num_segments, critique=crit), obs)

    def critique(self, task: Task, obs: ProposerObservation, proposal: tuple[int, ...]) -> Critique:
        text = self._fill("critic", task, obs.num_segments, proposed=format_propositions(proposal))
        reply = self._ask(text, obs)
        body = reply.text or ""
        valid = bool(re.search(r"\bVALID\b", body)) and not re.search(r"\bINVALID\b", body)
        return Critique(valid, body, reply)

    def refine(
        self, task: Task, obs: ProposerObservation, proposal: tuple[int, ...], critique: Critique
    ) -> ProposerReply:
        crit = (
            f"Your ranking {format_propositions(proposal)} was critiqued: {critique.text} "
            "Give the refined (or verified) ranking."
        )
        return self._ask(self._fill("proposer", task, obs.num_segments, critique=crit), obs)

    def summarize(
        self,
        task: Task,
        obs: ProposerObservation,
        proposal: tuple[int, ...],
        critique: Critique | None,
        format_feedback: str | None,
    ) -> ProposerReply:
        text = self._fill(
            "summarizer",
            task,
            obs.num_segments,
            proposed=format_propositions(proposal),
            critique=(critique.text if critique else "")
            + (f" {format_feedback}" if format_feedback else ""),
        )
        return self._ask(text, obs)


def tasks_to_convergence(
    calls_per_decision: np.ndarray,
    task_of_decision: np.ndarray,
    floor: float,
    tol: float | None = None,
    window: int = 3,
) -> int:
    """First task (1-based) from which the mean calls per decision over every later window of
    ``window`` tasks stays within ``floor + tol`` (default ``tol = max(0.25, 0.15 * floor)``);
    ``num_tasks + 1`` if it never settles."""
    tol = max(0.25, 0.15 * floor) if tol is None else tol
    calls = np.asarray(calls_per_decision, np.float64)
    tasks = np.asarray(task_of_decision)
    ids = np.unique(tasks)
    means = np.array([calls[tasks == t].mean() for t in ids])
    w = max(1, min(window, len(ids)))
    rolling = np.convolve(means, np.ones(w) / w, mode="valid")  # rolling[k]: tasks k..k+w-1
    ok = rolling <= floor + tol
    for k in range(len(rolling)):
        if ok[k:].all():
            return k + 1
    return len(ids) + 1


__all__ = [
    "ChatDoTRoles",
    "Critique",
    "DoTConfig",
    "DoTRecord",
    "DoTRoles",
    "SimulatedDoTConfig",
    "SimulatedDoTRoles",
    "dot_decide",
    "tasks_to_convergence",
]
