"""A recorded sequence of decisions: the on-disk format the DoUT experiments replay.

One ``.npz`` file (written atomically) with, for T decisions of N segments and K classes:

==================== ============ =========================================================
key                  shape/dtype  meaning
==================== ============ =========================================================
class_histogram      (T,N,K) f32  pixel fraction of class k in segment D_i
                                  (``perception.panorama.segment_class_histogram``)
<advisory input>     (T,N) f32 or one array per advisory input of the Evaluator's criteria table
                     (T,) f32     except the Proposer's order (``advisory.recorded_inputs``),
                                  named as the input; for the paper's table:
                                  ``obstacle_distance_m`` (d_i, m, +inf where no obstacle),
                                  ``cover_area_m2`` (S_cover), ``overlap_area_m2``
                                  (S_overlap), ``segment_yaw_rad`` (theta_i, world frame),
                                  ``prev_heading_rad`` (T,) (theta_(t-1), world frame)
task_index           (T,) i32     index into ``meta.tasks``
image_bytes          (B,) u8      optional: the T encoded panoramas for a VLM proposer
                                  (``render.render_for_vlm``), concatenated
image_offsets        (T+1,) i64   optional: image t is ``image_bytes[off[t]:off[t+1]]``
meta                 ()  str      JSON: format_version, class_names, tasks
                                  [{target, description, instance}], synthetic (bool),
                                  source (free text), image_mime, advisory_inputs (the
                                  names of the advisory input arrays; files written before
                                  it existed hold the paper's five)
==================== ============ =========================================================

Segment convention: D_0 at the image's left edge (behind, round the robot's left), D_(N-1)/2
holds the heading, D_(N-1) at the right edge. The search agent records real sequences in this
format; :func:`synthetic_sequence` makes procedural ones (documented as synthetic).
"""

from __future__ import annotations

import dataclasses
import io
import json
import os
from pathlib import Path
from typing import Any

import numpy as np

from get_jax.dout import advisory as adv
from get_jax.dout.advisory import AdvisoryInputs
from get_jax.dout.protocol import ProposerObservation, Task
from get_jax.io import atomic_write_bytes
from get_jax.perception.panorama import PanoramaSpec, segment_directions_world

FORMAT_VERSION = 1
# the advisory input arrays of files that do not name theirs (the paper's table)
DEFAULT_INPUTS = tuple(f.name for f in adv.recorded_inputs(adv.CRITERIA))
OTHER_KEYS = ("class_histogram", "task_index", "image_bytes", "image_offsets", "meta")

CAMPUS_CLASSES = ("road", "sidewalk", "building", "vegetation", "vehicle", "parking", "person")
BUILDINGS_CLASSES = (  # the class names of configs/scene/buildings.yaml the proposer reads
    "corridor",
    "wall",
    "door",
    "door_sign",
    "sign_building_A",
    "sign_building_B",
    "sign_building_C",
    "sign_building_D",
    "stairs",
)


def _known_inputs() -> dict[str, adv.InputField]:
    return {f.name: f for c in adv.registered() for f in adv.table_inputs((c,))}


@dataclasses.dataclass(frozen=True)
class DecisionSequence:
    """T recorded decisions (see the module docstring for the fields). The advisory inputs are
    also attributes (``seq.obstacle_distance_m``, (T, N))."""

    class_histogram: np.ndarray  # (T, N, K) float32
    inputs: AdvisoryInputs  # advisory inputs but the Proposer's order: (T, N) or (T,) float32
    task_index: np.ndarray  # (T,) int32
    class_names: tuple[str, ...]
    tasks: tuple[Task, ...]
    synthetic: bool = True
    source: str = ""
    images: tuple[bytes, ...] | None = None  # T encoded panoramas (optional)
    image_mime: str = "image/jpeg"

    def __post_init__(self) -> None:
        t, n, k = np.shape(self.class_histogram)
        known = _known_inputs()
        for key, v in self.inputs.values.items():
            if key in OTHER_KEYS:
                raise ValueError(f"advisory input name {key!r} is reserved by the file format")
            f = known.get(key)
            per_segment = f.per_segment if f is not None else np.ndim(v) == 2
            want = (t, n) if per_segment else (t,)
            if np.shape(v) != want:
                raise ValueError(f"{key} must be {want}, got {np.shape(v)}")
        if np.shape(self.task_index) != (t,):
            raise ValueError(f"task_index must be ({t},), got {np.shape(self.task_index)}")
        if len(self.class_names) != k:
            raise ValueError(f"{len(self.class_names)} class names for K={k} histogram columns")
        if self.images is not None and len(self.images) != t:
            raise ValueError(f"{len(self.images)} images for {t} decisions")
        ti = np.asarray(self.task_index)
        if t and (ti.min() < 0 or ti.max() >= len(self.tasks)):
            raise ValueError("task_index out of range of tasks")

    def __getattr__(self, name: str) -> Any:
        inputs = self.__dict__.get("inputs")
        if inputs is None or name not in inputs:
            raise AttributeError(name)
        return inputs[name]

    @property
    def num_decisions(self) -> int:
        return int(np.shape(self.class_histogram)[0])

    @property
    def num_segments(self) -> int:
        return int(np.shape(self.class_histogram)[1])

    def task(self, t: int) -> Task:
        return self.tasks[int(self.task_index[t])]

    def observation(self, t: int) -> ProposerObservation:
        d = self.inputs.values.get("obstacle_distance_m")
        return ProposerObservation(
            num_segments=self.num_segments,
            image=self.images[t] if self.images is not None else None,
            image_mime=self.image_mime,
            class_histogram=self.class_histogram[t],
            class_names=self.class_names,
            obstacle_distance_m=d[t] if d is not None else None,
            decision_id=t,
        )

    def segments(self, t: int) -> AdvisoryInputs:
        """The advisory inputs of decision ``t`` (all but the Proposer's order)."""
        return AdvisoryInputs({k: v[t] for k, v in self.inputs.values.items()})

    def save(self, path: str | os.PathLike[str]) -> Path:
        meta = {
            "format_version": FORMAT_VERSION,
            "class_names": list(self.class_names),
            "tasks": [dataclasses.asdict(t) for t in self.tasks],
            "synthetic": bool(self.synthetic),
            "source": self.source,
            "image_mime": self.image_mime,
            "advisory_inputs": list(self.inputs.names),
        }
        extra = {}
        if self.images is not None:
            extra["image_offsets"] = np.concatenate([[0], np.cumsum([len(b) for b in self.images])])
            extra["image_bytes"] = np.frombuffer(b"".join(self.images), np.uint8)
        buf = io.BytesIO()
        np.savez(
            buf,
            meta=np.asarray(json.dumps(meta)),
            class_histogram=self.class_histogram,
            task_index=self.task_index,
            **self.inputs.values,
            **extra,
        )
        return atomic_write_bytes(path, buf.getvalue())

    @staticmethod
    def load(path: str | os.PathLike[str]) -> DecisionSequence:
        with np.load(path, allow_pickle=False) as z:
            if "meta" not in z.files:
                raise ValueError(f"{path}: not a decision sequence, missing ['meta']")
            meta: dict[str, Any] = json.loads(str(z["meta"]))
            if meta.get("format_version") != FORMAT_VERSION:
                raise ValueError(
                    f"{path}: format_version {meta.get('format_version')}, expected "
                    f"{FORMAT_VERSION}"
                )
            names = tuple(meta.get("advisory_inputs", DEFAULT_INPUTS))
            missing = [k for k in ("class_histogram", *names, "task_index") if k not in z.files]
            if missing:
                raise ValueError(f"{path}: not a decision sequence, missing {missing}")
            inputs = AdvisoryInputs({k: np.asarray(z[k]) for k in names})
            hist, task_index = np.asarray(z["class_histogram"]), np.asarray(z["task_index"])
            images = None
            if "image_bytes" in z.files:
                data, off = z["image_bytes"].tobytes(), np.asarray(z["image_offsets"], np.int64)
                images = tuple(data[off[i] : off[i + 1]] for i in range(len(off) - 1))
        return DecisionSequence(
            class_histogram=hist,
            inputs=inputs,
            task_index=task_index,
            class_names=tuple(meta["class_names"]),
            tasks=tuple(Task(**t) for t in meta["tasks"]),
            synthetic=bool(meta["synthetic"]),
            source=str(meta.get("source", "")),
            images=images,
            image_mime=str(meta.get("image_mime", "image/jpeg")),
        )


def synthetic_sequence(
    seed: int = 0,
    num_tasks: int = 8,
    decisions_per_task: int = 10,
    scene: str = "campus",
    num_segments: int = 11,
    images: bool = False,
) -> DecisionSequence:
    """A procedural (synthetic) decision sequence; deterministic given ``seed``.

    Per decision: a class histogram per segment (a few dominant classes, target-relevant ones
    in some segments), obstacle distances (log-normal about 3 m, about 1 in 5 segments closer
    than 1 m, some with no obstacle: +inf), covered areas 5-40 m^2 with high explored overlap
    behind the robot (where it came from) and random overlap elsewhere, segment directions from
    ``perception.panorama.segment_directions_world`` (D_0 behind via the left) and
    ``theta_(t-1)`` near the current yaw. With ``images`` each decision also gets a labelled
    panorama for VLM proposers: every segment's columns painted in horizontal bands of class
    colours in proportion to its histogram, drawn by ``render.render_for_vlm`` (JPEG 440x220).
    """
    if scene == "campus":
        classes = CAMPUS_CLASSES
        tasks = (Task("vehicle", "Find the target vehicle."),)
    elif scene == "buildings":
        classes = BUILDINGS_CLASSES
        tasks = (Task("classroom", "Find classroom A-105.", instance="A-105"),)
    else:
        raise ValueError(f"scene must be 'campus' or 'buildings', got {scene!r}")
    rng = np.random.default_rng(seed)
    n, k = num_segments, len(classes)
    t_total = num_tasks * decisions_per_task
    hist = rng.dirichlet(np.full(k, 0.3), size=(t_total, n)).astype(np.float32)
    dist = np.exp(rng.normal(np.log(3.0), 0.6, size=(t_total, n)))
    close = rng.random((t_total, n)) < 0.2
    dist = np.where(close, rng.uniform(0.2, 1.0, size=(t_total, n)), dist)
    dist = np.where(rng.random((t_total, n)) < 0.1, np.inf, dist).astype(np.float32)
    cover = rng.uniform(5.0, 40.0, size=(t_total, n))
    c = (n - 1) / 2
    behind = np.abs(np.arange(n) - c) >= c - 1  # the two segments at either edge
    frac = np.where(behind, rng.uniform(0.5, 1.0, (t_total, n)), rng.beta(1.0, 3.0, (t_total, n)))
    overlap = (cover * frac).astype(np.float32)
    yaw = np.cumsum(rng.normal(0.0, 0.5, size=t_total))
    theta = np.asarray(segment_directions_world(PanoramaSpec(4 * n, 2 * n, n), yaw), np.float32)
    prev = np.angle(np.exp(1j * (yaw + rng.normal(0.0, 0.3, size=t_total)))).astype(np.float32)
    task_index = np.zeros(t_total, np.int32)
    pictures = _paint(hist, rng) if images else None
    return DecisionSequence(
        class_histogram=hist,
        inputs=AdvisoryInputs.of(
            obstacle_distance_m=dist,
            cover_area_m2=cover.astype(np.float32),
            overlap_area_m2=overlap,
            segment_yaw_rad=theta,
            prev_heading_rad=prev,
        ),
        task_index=task_index,
        class_names=classes,
        tasks=tasks,
        synthetic=True,
        images=pictures,
        source=f"synthetic_sequence(seed={seed}, scene={scene!r}, tasks={num_tasks}x"
        f"{decisions_per_task})",
    )


def _paint(hist: np.ndarray, rng: np.random.Generator) -> tuple[bytes, ...]:
    from get_jax.perception.render import render_for_vlm

    t_total, n, k = hist.shape
    spec = PanoramaSpec(20 * n, 10 * n, n)
    colours = rng.integers(0, 256, size=(k, 3), dtype=np.uint8)
    cols = np.array_split(np.arange(spec.width_px), n)
    out = []
    for t in range(t_total):
        rgb = np.zeros((spec.height_px, spec.width_px, 3), np.uint8)
        for i in range(n):
            rows = np.round(np.cumsum(hist[t, i]) * spec.height_px).astype(int)
            start = 0
            for c in range(k):
                rgb[start : rows[c], cols[i][0] : cols[i][-1] + 1] = colours[c]
                start = rows[c]
        out.append(render_for_vlm(rgb, spec, 440, 220, "jpeg", 80))
    return tuple(out)


def task_boundaries(decisions_per_task: int, num_decisions: int) -> np.ndarray:
    """Task number of each decision when a sequence holds equal-length tasks."""
    return np.arange(num_decisions) // max(1, decisions_per_task)
