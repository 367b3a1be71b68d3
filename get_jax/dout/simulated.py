"""A simulated Proposer for offline experiments: an LLM-like ranker that learns in context.

It ranks segments from what the panorama shows, with an LLM's typical weaknesses:

- **Commonsense relevance.** Per segment ``i``, ``rel_i = sum_k seen[i, k] * R[target][class_k]``
  where ``seen = 1 - exp(-hist / presence_fraction)`` says how clearly class k shows in D_i
  (``hist`` = ``ProposerObservation.class_histogram``, the pixel fraction of class k in D_i): like
  a person looking at the picture, a distant sign or a few cars count about as much as a close
  one, and a class is "there" once it covers a few ``presence_fraction`` of the segment.
  A class that names the task's instance (a ``{instance_prefix}`` key: building A's sign for
  classroom A-105) is a *cue*: noticed at a tenth of the pixels (``cue_presence_fraction``) and
  worth ``cue_bonus`` standardised units on top, as a reader who spots "Building A" from afar
  heads there whatever else the picture shows.
  The relevance table is per target (``relevance`` in config, e.g. vehicle ->
  parking, vehicle, road; classroom -> building sign, corridor, door). A relevance key may hold
  ``{instance_prefix}``, replaced by the task instance's prefix in lower case ("A-105" -> "a"), so
  the "Building A" sign class ``sign_building_A`` is relevant to classroom A-105. A key with
  ``*`` is a pattern (``fnmatch``, case-insensitive) for the classes no plain key names, e.g.
  ``sign_building_*: -0.3``: another building's sign points away from the target. Negative
  relevance is allowed.
- **Reading.** Classes whose pixels carry text (``text_classes``: the building signs) are read
  only where they span at least ``legible_rows_px`` rows of the image a vision-language model is
  sent (``ProposerObservation.class_rows_px``; 8 rows of the 768-row panorama: an 8 m x 1.8 m
  roof sign is read out to about 55 m, a 4 m x 1.5 m corridor-end sign to about 45 m). A sign
  too small to read shows as an unreadable board: relevance 0 and no cue. Without row counts
  (synthetic or replayed sequences) every sign is legible.
- **Poor distance sense.** It sees ``d~_i = d_i * exp(distance_noise * eps)`` (log-normal, so
  "how far" is only roughly known) through the feature ``near_i = exp(-d~_i / 1 m)``.
- **No exploration history.** It never sees S_cover / S_overlap (the Evaluator's C_r).
- **Noise** ``score_noise`` on every score, and **format or count errors** at rate
  ``format_error_rate`` (missing braces, commas, a dropped item, a duplicate, an out-of-range
  index).

Its score of segment ``i`` is ``s_i = w . z_i + noise`` over per-decision standardised features
``z = (rel, near, turn)`` (relevance is centred and divided by ``max(std, relevance_floor)``:
a panorama where every direction shows about the same relevant pixel fraction gives no
preference, instead of magnifying small differences into a strong one) with
``turn_i = 1 - cos(2 pi (i - c) / N)`` (it knows the segment geometry from the prompt); it
lists segments by ascending ``s``. Initial weights ``w0`` rank by
relevance with a slight preference for the heading.

Initial weights ``w0`` slightly favour turning (an LLM tends to propose course corrections and
already-explored areas, paper Fig. 5).

**In-context learning** (``learning: true``): each Evaluator feedback in the memory (D*, C* of a
past decision) is consumed once. The Evaluator's correction of each segment's place,
``delta_i = pos_D*(i) - pos_D(i)`` (standardised), drives a normalised step
``w += learning_rate * z^T delta / |z|^2`` on the criteria weights (near, turn); the commonsense
relevance weight is kept. The step vanishes when D = D*, so the agreement rises and settles
(paper Fig. 6), below 1 because the proposer cannot see C_r and is noisy. Mandatory feedback lowers
the format error rate by the factor ``format_learning`` each time it is received. With learning
off the ranking rule and the error rate stay fixed. Deterministic given ``seed``.
"""

from __future__ import annotations

import collections
import dataclasses
import fnmatch
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from get_jax.dout.criteria import format_propositions
from get_jax.dout.prompts import PromptTemplate, build_prompt, request_key
from get_jax.dout.protocol import FeedbackMemory, ProposerObservation, ProposerReply, Task, Usage

DEFAULT_RELEVANCE: dict[str, dict[str, float]] = {
    "vehicle": {"vehicle": 1.0, "parking": 0.9, "road": 0.5, "building": 0.05},
    "classroom": {
        "sign_building_{instance_prefix}": 1.0,
        "door_sign": 0.8,
        "door": 0.7,
        "corridor": 0.6,
        "sign_building_*": -0.3,
        "walkway": 0.2,
        "floor": 0.4,
        "wall": 0.3,
        "pillar": 0.2,
        "lawn": -0.2,
        "tree": -0.2,
    },
}

ERROR_KINDS = ("no_braces", "commas", "drop_item", "duplicate", "out_of_range")


@dataclasses.dataclass(frozen=True)
class SimulatedProposerConfig:
    """``configs/proposer/simulated.yaml`` (keys equal these field names)."""

    seed: int = 0
    learning: bool = True  # in-context learning from the Evaluator's feedback
    learning_rate: float = 1.0  # normalised step per consumed feedback
    w0: tuple[float, float, float] = (-1.0, 0.0, -0.3)  # initial weights of (rel, near, turn)
    score_noise: float = 0.1  # std of the score noise, in standardised units
    distance_noise: float = 0.5  # log-normal sigma of the perceived obstacle distance
    format_error_rate: float = 0.5  # initial probability of a mandatory violation per reply
    format_learning: float = 0.5  # error rate multiplier per mandatory feedback received
    error_kinds: tuple[str, ...] = ERROR_KINDS
    relevance: Mapping[str, Mapping[str, float]] | None = None  # target -> class -> relevance
    presence_fraction: float = 0.002  # pixel fraction at which a class is 63 % "seen"
    relevance_floor: float = 0.1  # relevance spread under this gives no preference
    cue_bonus: float = 5.0  # extra standardised relevance where the instance's own cue shows
    cue_presence_fraction: float = 0.0002  # a cue (a sign, a few px far off) is noticed sooner
    text_classes: tuple[str, ...] = ("sign_building_*",)  # fnmatch patterns of text classes
    legible_rows_px: float = 8.0  # a text class is read where it spans this many image rows
    prompt: str = "dout_v1"  # prompt template name (for tokens and the cassette key)
    chars_per_token: float = 4.0  # token estimate of the prompt and reply

    @staticmethod
    def from_config(cfg: Mapping[str, Any]) -> SimulatedProposerConfig:
        names = {f.name for f in dataclasses.fields(SimulatedProposerConfig)}
        kw = {k: v for k, v in dict(cfg).items() if k in names}
        for k in ("w0", "error_kinds", "text_classes"):
            if k in kw:
                kw[k] = tuple(kw[k])
        if "relevance" in kw and kw["relevance"] is not None:
            kw["relevance"] = {t: dict(m) for t, m in dict(kw["relevance"]).items()}
        cfg_obj = SimulatedProposerConfig(**kw)
        bad = [e for e in cfg_obj.error_kinds if e not in ERROR_KINDS]
        if bad:
            raise ValueError(f"unknown error_kinds {bad}; allowed {ERROR_KINDS}")
        return cfg_obj


def _standardise(x: np.ndarray) -> np.ndarray:
    s = x.std()
    return (x - x.mean()) / s if s > 1e-9 else np.zeros_like(x)


class SimulatedProposer:
    """See the module docstring. ``weights`` is the current (rel, near, turn) rule."""

    def __init__(
        self,
        config: SimulatedProposerConfig = SimulatedProposerConfig(),
        template: PromptTemplate | None = None,
        name: str = "simulated",
    ):
        self.config = config
        self.name = name
        self.template = template or PromptTemplate.load(config.prompt)
        self.rng = np.random.default_rng(config.seed)
        self.weights = np.asarray(config.w0, np.float64)
        self.format_error_rate = float(config.format_error_rate)
        self.relevance = {t: dict(m) for t, m in (config.relevance or DEFAULT_RELEVANCE).items()}
        self._features: collections.OrderedDict[int, np.ndarray] = collections.OrderedDict()
        self._consumed: set[int] = set()
        self.updates = 0

    # -- perception ------------------------------------------------------------------------
    def relevance_vector(self, task: Task, class_names: tuple[str, ...]) -> np.ndarray:
        """(K,) relevance of each class to the task's target (0 for unknown classes)."""
        table = self.relevance.get(task.target, {})
        prefix = (task.instance or "").split("-")[0].strip().lower()
        resolved: dict[str, float] = {}
        patterns: list[tuple[str, float]] = []
        for key, val in table.items():
            if "{instance_prefix}" in key:
                if not prefix:
                    continue
                key = key.replace("{instance_prefix}", prefix)
            key = key.lower()
            if "*" in key or "?" in key:
                patterns.append((key, float(val)))
            else:
                resolved[key] = max(float(val), resolved.get(key, -np.inf))
        out = []
        for c in class_names:
            c = c.lower()
            if c in resolved:
                out.append(resolved[c])
                continue
            hits = [v for pat, v in patterns if fnmatch.fnmatchcase(c, pat)]
            out.append(max(hits) if hits else 0.0)
        return np.array(out, np.float64)

    def cue_vector(self, task: Task, class_names: tuple[str, ...]) -> np.ndarray:
        """(K,) 1 for the classes that name the task's instance (the relevance keys holding
        ``{instance_prefix}``, e.g. ``sign_building_A`` for classroom A-105), else 0."""
        prefix = (task.instance or "").split("-")[0].strip().lower()
        if not prefix:
            return np.zeros(len(class_names))
        keys = {
            k.replace("{instance_prefix}", prefix).lower()
            for k in self.relevance.get(task.target, {})
            if "{instance_prefix}" in k
        }
        return np.array([1.0 if c.lower() in keys else 0.0 for c in class_names])

    def legible(self, obs: ProposerObservation) -> np.ndarray:
        """(N, K) bool: where each class can be read (text classes tall enough, module
        docstring); every other class everywhere."""
        k = len(obs.class_names)
        pats = [p.lower() for p in self.config.text_classes]
        text = np.array([any(fnmatch.fnmatchcase(c.lower(), p) for p in pats)
                         for c in obs.class_names], bool)  # fmt: skip
        if obs.class_rows_px is None or not text.any():
            return np.ones((obs.num_segments, k), bool)
        rows = np.asarray(obs.class_rows_px, np.float64)
        if rows.shape != (obs.num_segments, k):
            raise ValueError(f"class_rows_px must be ({obs.num_segments}, {k}), got {rows.shape}")
        return ~text[None, :] | (rows >= self.config.legible_rows_px)

    def features(self, task: Task, obs: ProposerObservation, noise: bool = True) -> np.ndarray:
        """(N, 3) standardised (rel, near, turn) as this proposer perceives them (draws distance
        noise unless ``noise=False``)."""
        n = obs.num_segments
        if obs.class_histogram is not None and len(obs.class_names):
            hist = np.asarray(obs.class_histogram, np.float64)
            if hist.shape != (n, len(obs.class_names)):
                raise ValueError(
                    f"class_histogram must be ({n}, {len(obs.class_names)}), got {hist.shape}"
                )
            hist = np.where(self.legible(obs), hist, 0.0)  # an unreadable sign: no relevance
            seen = 1.0 - np.exp(
                -np.maximum(np.nan_to_num(hist), 0.0) / self.config.presence_fraction
            )
            rel = seen @ self.relevance_vector(task, obs.class_names)
            cue_seen = 1.0 - np.exp(
                -np.maximum(np.nan_to_num(hist), 0.0) / self.config.cue_presence_fraction
            )
            cue = np.max(cue_seen * self.cue_vector(task, obs.class_names)[None, :], axis=1)
        else:
            rel = cue = np.zeros(n)
        if obs.obstacle_distance_m is not None:
            d = np.asarray(obs.obstacle_distance_m, np.float64)
            d = np.where(np.isfinite(d), d, 1e3)
            eps = self.rng.normal(size=n) if noise else np.zeros(n)
            d_seen = np.maximum(d, 0.0) * np.exp(self.config.distance_noise * eps)
            near = np.exp(-d_seen / 1.0)
        else:
            near = np.zeros(n)
        c = (n - 1) / 2
        turn = 1.0 - np.cos(2 * np.pi * (np.arange(n) - c) / n)
        rel = (rel - rel.mean()) / max(float(rel.std()), self.config.relevance_floor)
        rel = rel + self.config.cue_bonus * cue
        return np.stack([rel, _standardise(near), _standardise(turn)], axis=1)

    def ranking(self, task: Task, obs: ProposerObservation) -> list[int]:
        """The current rule's noise-free list D for ``obs`` (draws no random numbers; for probes
        such as the paper's Fig. 5, the same panorama ranked after more and more iterations)."""
        z = self.features(task, obs, noise=False)
        n = z.shape[0]
        return [int(i) for i in np.lexsort((np.arange(n), z @ self.weights))]

    # -- learning --------------------------------------------------------------------------
    def _learn(self, memory: FeedbackMemory) -> None:
        if not self.config.learning:
            return
        for fb in memory.evaluations:
            if fb.decision_id in self._consumed or fb.decision_id not in self._features:
                continue
            self._consumed.add(fb.decision_id)
            z, own = self._features[fb.decision_id]
            n = z.shape[0]
            pos_star = np.empty(n)
            pos_star[np.asarray(fb.ranking)] = np.arange(n)
            pos_own = np.empty(n)
            pos_own[np.asarray(own)] = np.arange(n)
            # The Evaluator's correction of each segment's place, in standardised units.
            delta = (pos_star - pos_own) / max(1.0, float(np.std(np.arange(n))))
            step = self.config.learning_rate * (z.T @ delta) / (float((z * z).sum()) + 1e-9)
            step[0] = 0.0  # the commonsense relevance prior is kept; only the criteria are learnt
            self.weights = self.weights + step
            self.updates += 1

    # -- the protocol ----------------------------------------------------------------------
    def propose(
        self,
        task: Task,
        observation: ProposerObservation,
        memory: FeedbackMemory,
        deadline: float | None = None,
    ) -> ProposerReply:
        t0 = time.perf_counter()
        del deadline
        n = observation.num_segments
        retry = len(memory.mandatory) > 0
        if retry and self.config.learning:
            self.format_error_rate *= self.config.format_learning
        self._learn(memory)
        prompt = build_prompt(self.template, task, n, memory)
        z = self.features(task, observation)
        score = z @ self.weights + self.config.score_noise * self.rng.normal(size=n)
        order = [int(i) for i in np.lexsort((np.arange(n), score))]
        self._features[observation.decision_id] = (z, order)
        while len(self._features) > 64:
            self._features.popitem(last=False)
        if self.rng.random() < self.format_error_rate and self.config.error_kinds:
            kind = self.config.error_kinds[int(self.rng.integers(len(self.config.error_kinds)))]
            listing = self._corrupt(order, kind)
        else:
            listing = format_propositions(order)
        top = order[0]
        text = f"D{top} looks most promising for {task.description.rstrip('.')}. {listing}"
        cpt = self.config.chars_per_token
        usage = Usage(
            prompt_tokens=int((len(prompt.system) + len(prompt.user)) / cpt),
            completion_tokens=max(1, int(len(text) / cpt)),
        )
        return ProposerReply(
            text=text,
            usage=usage,
            latency_ms=(time.perf_counter() - t0) * 1e3,
            cost_usd=0.0,
            calls=1,
            finish_reason="stop",
            model=self.name,
            prompt_version=prompt.version,
            prompt_key=request_key(prompt, observation.image),
        )

    def _corrupt(self, order: list[int], kind: str) -> str:
        n = len(order)
        if kind == "no_braces":
            return " ".join(f"D{i}" for i in order)
        if kind == "commas":
            return "{" + ", ".join(f"D{i}" for i in order) + "}"
        if kind == "drop_item":
            k = int(self.rng.integers(1, 3))
            return format_propositions(order[: n - k])
        if kind == "duplicate":
            out = list(order)
            out[-1] = out[0]
            return format_propositions(out)
        out = list(order)
        out[int(self.rng.integers(n))] = n + int(self.rng.integers(0, 3))
        return format_propositions(out)
