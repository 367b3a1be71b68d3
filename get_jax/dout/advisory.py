"""The Evaluator's advisory criteria as a table (paper appendix "Criteria Design Details").

Eq. ``merge_criteria`` scores each segment ``i`` of a decision as ``C_i = sum_c w_c * C_c,i`` over
the criteria ``c`` of a table, a tuple of :class:`Criterion` (the paper's, :data:`CRITERIA`)::

    name     weight      paper            C_c,i
    order    w_order     l1 = 2.5         Order(i), the position of D_i in the Proposer's list
    safety   w_safety    l2 = 10          C_s,i = max(0, d_safe - d_i)^2, d_safe = 1 m
    revisit  w_revisit   l3 = 3           C_r,i = S_overlap,i / S_cover,i (0 where S_cover <= 0)
    turn     w_turn      l4 = 1.5         C_d,i = 1 - cos(theta_i - theta_(t-1))

Everything downstream is derived from the table it is given (:class:`~get_jax.dout.evaluator.
EvaluatorSpec` holds it): the weight vector ``w (C,)`` and its config keys ``w_<name>``, the
criterion parameters (``d_safe_m``) and their config keys, the inputs a decision needs
(:func:`table_inputs`, each an :class:`InputField`), the decision sequences' arrays, the bundle's
``evaluate`` signature, the rescore metrics ``mean_rank_<name>`` and kinds ``off_<name>``, and the
report's columns.

A new criterion is one :class:`Criterion` value: a name, the inputs it reads (existing
:class:`InputField` values or new ones), a pure ``fn(params, inputs) -> (N,)`` over one decision
(jnp only, no jit of its own; ``params`` maps the criterion's :class:`Parameter` names to ()
arrays, ``inputs`` is an :class:`AdvisoryInputs`), its default weight, and optionally its own
parameters. Pass ``EvaluatorSpec(criteria=CRITERIA + (new,))``; :func:`register` it as well when a
config (``evaluator.criteria: [...]``), a bundle manifest or the rescore CLI must find it by name.
The table is static (part of the spec: changing it recompiles), the weights and parameters are
dynamic (sweeping them never does).

Input validity (one rule per :class:`InputField`): NaN, and ``-inf``, are never valid; ``+inf`` is
valid only where ``inf_ok`` (``d_i = +inf``: no obstacle in the sector). A scalar input (one value
per decision, ``prev_heading_rad``) that is invalid makes every segment invalid.

This module is pure (no mapping or perception imports); :mod:`get_jax.dout.segment_inputs` builds
the inputs of a scan from the sensors and maps.
"""

from __future__ import annotations

import dataclasses
import math
import re
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from get_jax.pytree import pytree_dataclass

_NAME = re.compile(r"^[a-z][a-z0-9_]*$")
SOURCES = ("proposer", "maps", "decision")


@dataclasses.dataclass(frozen=True)
class InputField:
    """One input of the advisory criteria (an array per decision)."""

    name: str  # key in AdvisoryInputs, in decision sequences and in the bundle's signature
    per_segment: bool = True  # (N,) one value per segment, else () one per decision
    integer: bool = False  # int32 (Order), else float32
    inf_ok: bool = False  # +inf is a valid value (d_i: no obstacle in the sector)
    source: str = "maps"  # "proposer": from the Proposer's list D (not in decision sequences);
    # "maps": from the scan and the maps; "decision": the decision loop's own state
    doc: str = ""

    def __post_init__(self) -> None:
        if not _NAME.match(self.name):
            raise ValueError(f"input name must be a lower-case identifier, got {self.name!r}")
        if self.source not in SOURCES:
            raise ValueError(
                f"input {self.name}: source must be one of {SOURCES}, got {self.source!r}"
            )

    @property
    def dtype(self) -> np.dtype:
        return np.dtype(np.int32 if self.integer else np.float32)

    def shape(self, num_segments: int) -> tuple[int, ...]:
        return (num_segments,) if self.per_segment else ()

    def valid(self, x: Any) -> Any:
        """Elementwise validity of values of this input (jnp or NumPy arrays)."""
        xp = jnp if isinstance(x, jax.Array) else np
        if self.integer:
            return xp.ones(xp.shape(x), bool)
        return ~xp.isnan(x) & (x != -xp.inf) if self.inf_ok else xp.isfinite(x)


@dataclasses.dataclass(frozen=True)
class Parameter:
    """A criterion's own dynamic parameter (swept like a weight; config key = its name)."""

    name: str  # e.g. "d_safe_m"
    default: float
    doc: str = ""

    def __post_init__(self) -> None:
        if not _NAME.match(self.name) or self.name.startswith("w_"):
            raise ValueError(
                f"parameter name must be a lower-case identifier not starting "
                f"with 'w_', got {self.name!r}"
            )
        if not math.isfinite(self.default):
            raise ValueError(f"parameter {self.name}: default must be finite, got {self.default!r}")


@dataclasses.dataclass(frozen=True, eq=False)
class Criterion:
    """One row of the table: ``C_c,i = fn(params, inputs)``, weighted by ``w_<name>``.

    Compared and hashed by identity (a criterion is one definition; the registry hands out the
    same object for a name), which keeps a spec holding the table cheap to hash on every
    jitted call."""

    name: str  # readable name; weight key "w_<name>", metric "mean_rank_<name>"
    symbol: str  # the paper's symbol, e.g. "C_s"
    inputs: tuple[InputField, ...]  # what fn reads
    fn: Callable[[Mapping[str, jax.Array], AdvisoryInputs], jax.Array]  # -> (N,) float32
    default_weight: float  # the paper's lambda
    params: tuple[Parameter, ...] = ()  # its own parameters (fn reads params[p.name])
    recorded: bool = True  # written to DecisionRecord.evaluation under its name (Order is
    # not: the record has the Proposer's list itself)
    doc: str = ""

    def __post_init__(self) -> None:
        if not _NAME.match(self.name):
            raise ValueError(f"criterion name must be a lower-case identifier, got {self.name!r}")
        object.__setattr__(self, "inputs", tuple(self.inputs))
        object.__setattr__(self, "params", tuple(self.params))
        if not all(isinstance(f, InputField) for f in self.inputs):
            raise TypeError(f"criterion {self.name}: inputs must be InputField values")
        if not all(isinstance(p, Parameter) for p in self.params):
            raise TypeError(f"criterion {self.name}: params must be Parameter values")
        if not (math.isfinite(self.default_weight) and self.default_weight >= 0):
            raise ValueError(
                f"criterion {self.name}: default_weight must be finite and >= 0, "
                f"got {self.default_weight!r}"
            )

    @property
    def weight_key(self) -> str:
        return f"w_{self.name}"

    @property
    def masked(self) -> bool:
        """Its value is NaN on invalid segments (it reads the maps); a criterion of the
        Proposer's list alone (Order) stays defined there."""
        return any(f.source != "proposer" for f in self.inputs)


@pytree_dataclass
class AdvisoryInputs:
    """The inputs of one decision (leading axes T allowed in batched calls), by input name.

    ``values`` maps :class:`InputField` names to arrays (jax or NumPy): ``(N,)`` per-segment
    inputs, ``()`` per-decision ones. Read them as attributes (``inputs.obstacle_distance_m``) or
    items. The map stack fills the map-side inputs, the decision loop adds ``order`` and
    ``prev_heading_rad`` (:meth:`replace`); :meth:`~get_jax.dout.evaluator.Evaluator.make_inputs`
    checks the set against the Evaluator's table.
    """

    values: dict[str, Any]

    @staticmethod
    def of(**values: Any) -> AdvisoryInputs:
        return AdvisoryInputs(dict(values))

    def __getattr__(self, name: str) -> Any:
        values = self.__dict__.get("values")
        if values is None or name.startswith("__"):
            raise AttributeError(name)
        try:
            return values[name]
        except KeyError:
            raise AttributeError(
                f"AdvisoryInputs has no input {name!r}; it holds {sorted(values)}"
            ) from None

    def __getitem__(self, name: str) -> Any:
        return self.values[name]

    def __contains__(self, name: object) -> bool:
        return name in self.values

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.values)

    def replace(self, **values: Any) -> AdvisoryInputs:
        """A copy with these inputs added or replaced."""
        return AdvisoryInputs({**self.values, **values})

    def select(self, names: Iterable[str]) -> AdvisoryInputs:
        """A copy holding only ``names`` (each must be present)."""
        names = tuple(names)
        missing = [k for k in names if k not in self.values]
        if missing:
            raise ValueError(f"advisory inputs missing {missing}; they hold {sorted(self.values)}")
        return AdvisoryInputs({k: self.values[k] for k in names})


# ---------------------------------------------------------------------------------------------
# The paper's inputs and criteria

ORDER_INPUT = InputField(
    "order",
    integer=True,
    source="proposer",
    doc="Order(i): the 0-based position of D_i in the Proposer's list D",
)
OBSTACLE_DISTANCE = InputField(
    "obstacle_distance_m",
    inf_ok=True,
    doc="d_i: nearest obstacle in sector i (robot height band), m; +inf where none "
    "(perception.panorama.segment_obstacle_distance)",
)
COVER_AREA = InputField(
    "cover_area_m2",
    doc="S_cover: LiDAR-covered free area of sector i, m^2 (dout.segment_inputs.segment_areas)",
)
OVERLAP_AREA = InputField(
    "overlap_area_m2",
    doc="S_overlap: its part already explored before this scan, m^2 (same)",
)
SEGMENT_YAW = InputField(
    "segment_yaw_rad",
    doc="theta_i: centre direction of D_i, world frame (panorama.segment_directions_world)",
)
PREV_HEADING = InputField(
    "prev_heading_rad",
    per_segment=False,
    source="decision",
    doc="theta_(t-1): movement direction chosen at the previous decision, world frame (the "
    "current yaw before the first; dout.segment_inputs.previous_heading)",
)
D_SAFE = Parameter("d_safe_m", 1.0, "d_safe of C_s, m")


def repeat_ratio(s_overlap_m2: jax.Array, s_cover_m2: jax.Array) -> jax.Array:
    """C_r,i = S_overlap / S_cover, defined as 0 where S_cover <= 0 (nothing seen: no evidence
    of repetition)."""
    safe = s_cover_m2 > 0
    return jnp.where(safe, s_overlap_m2 / jnp.where(safe, s_cover_m2, 1.0), 0.0)


def _order(p: Mapping[str, jax.Array], x: AdvisoryInputs) -> jax.Array:
    return x.order.astype(jnp.float32)


def _safety(p: Mapping[str, jax.Array], x: AdvisoryInputs) -> jax.Array:
    gap = jnp.maximum(0.0, p["d_safe_m"] - x.obstacle_distance_m)
    return gap * gap


def _revisit(p: Mapping[str, jax.Array], x: AdvisoryInputs) -> jax.Array:
    return repeat_ratio(x.overlap_area_m2, x.cover_area_m2)


def _turn(p: Mapping[str, jax.Array], x: AdvisoryInputs) -> jax.Array:
    return 1.0 - jnp.cos(x.segment_yaw_rad - x.prev_heading_rad)


ORDER = Criterion(
    "order",
    "Order",
    (ORDER_INPUT,),
    _order,
    2.5,
    recorded=False,
    doc="follow the Proposer: the position of D_i in its list",
)
SAFETY = Criterion(
    "safety",
    "C_s",
    (OBSTACLE_DISTANCE,),
    _safety,
    10.0,
    params=(D_SAFE,),
    doc="keep clear of obstacles: max(0, d_safe - d_i)^2",
)
REVISIT = Criterion(
    "revisit",
    "C_r",
    (COVER_AREA, OVERLAP_AREA),
    _revisit,
    3.0,
    doc="avoid explored ground: S_overlap / S_cover",
)
TURN = Criterion(
    "turn",
    "C_d",
    (SEGMENT_YAW, PREV_HEADING),
    _turn,
    1.5,
    doc="keep the direction: 1 - cos(theta_i - theta_(t-1))",
)
CRITERIA: tuple[Criterion, ...] = (ORDER, SAFETY, REVISIT, TURN)  # l1..l4 of the paper


# ---------------------------------------------------------------------------------------------
# Registry (names -> criteria, for configs, bundle manifests and the rescore CLI)

_REGISTRY: dict[str, Criterion] = {}


def register(criterion: Criterion) -> Criterion:
    """Make ``criterion`` findable by name; returns it. Another criterion of the same name is
    refused (re-registering the same one is a no-op)."""
    old = _REGISTRY.get(criterion.name)
    if old is not None and old != criterion:
        raise ValueError(f"another advisory criterion is already registered as {criterion.name!r}")
    _REGISTRY[criterion.name] = criterion
    return criterion


def registered() -> tuple[Criterion, ...]:
    return tuple(_REGISTRY.values())


def resolve(names: Iterable[str | Criterion]) -> tuple[Criterion, ...]:
    """Criteria from names (registered) or Criterion values, checked as a table."""
    out = []
    for n in names:
        if isinstance(n, Criterion):
            out.append(n)
            continue
        c = _REGISTRY.get(str(n))
        if c is None:
            raise ValueError(f"unknown advisory criterion {n!r}; registered: {sorted(_REGISTRY)}")
        out.append(c)
    return check_table(out)


for _c in CRITERIA:
    register(_c)


# ---------------------------------------------------------------------------------------------
# Everything derived from a table


def check_table(criteria: Sequence[Criterion]) -> tuple[Criterion, ...]:
    """The table as a tuple after checking it: at least one criterion, distinct names, and one
    definition per input and parameter name."""
    criteria = tuple(criteria)
    if not criteria:
        raise ValueError("the advisory criteria table is empty")
    if not all(isinstance(c, Criterion) for c in criteria):
        raise TypeError(f"criteria must be Criterion values, got {criteria!r}")
    names = [c.name for c in criteria]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"advisory criteria named more than once: {dup}")
    table_inputs(criteria)
    parameters(criteria)
    return criteria


def criterion_names(criteria: Sequence[Criterion]) -> tuple[str, ...]:
    return tuple(c.name for c in criteria)


def weight_keys(criteria: Sequence[Criterion]) -> tuple[str, ...]:
    """Config keys of the weights, in table order: ``("w_order", "w_safety", ...)``."""
    return tuple(c.weight_key for c in criteria)


def default_weights(criteria: Sequence[Criterion]) -> tuple[float, ...]:
    return tuple(float(c.default_weight) for c in criteria)


def _unique(items: Iterable[Any], kind: str) -> tuple[Any, ...]:
    seen: dict[str, Any] = {}
    for it in items:
        old = seen.setdefault(it.name, it)
        if old != it:
            raise ValueError(f"two different advisory {kind}s are named {it.name!r}")
    return tuple(seen.values())


def table_inputs(criteria: Sequence[Criterion]) -> tuple[InputField, ...]:
    """The inputs a decision needs: ``order`` (the tie rule reads it) and every criterion's
    inputs, in order of first use."""
    return _unique([ORDER_INPUT, *(f for c in criteria for f in c.inputs)], "input")


def parameters(criteria: Sequence[Criterion]) -> tuple[Parameter, ...]:
    """The criteria's parameters, in order of first use (each name once)."""
    return _unique([p for c in criteria for p in c.params], "parameter")


def config_keys(criteria: Sequence[Criterion]) -> tuple[str, ...]:
    """The evaluator config keys of a table's weights and parameters."""
    return (*weight_keys(criteria), *(p.name for p in parameters(criteria)))


def recorded_inputs(criteria: Sequence[Criterion]) -> tuple[InputField, ...]:
    """The inputs a decision sequence stores (all but the Proposer's)."""
    return tuple(f for f in table_inputs(criteria) if f.source != "proposer")
