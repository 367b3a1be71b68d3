"""Reasoning search: one DoUT decision (D*, C*) -> a local target (paper "Reasoning Search").

Per cycle (DESIGN §3): the Proposer ranks the N panorama segments from what it sees (the class
histogram per segment, the encoded panorama for a vision-language model, the per-segment obstacle
distance it perceives noisily); the Evaluator checks the mandatory format (retry with feedback)
and re-ranks with the advisory criteria (safety ``d_i``, repeated exploration
``S_overlap/S_cover``, direction change against the previous heading), ``dout.loop.dout_decide``.
The ranked D* goes to ``planning.local_target`` (the paper's search-path generation rules: the
first ranked direction with a reachable, known-free target at the continuous-movement distance).
Segments that stuck recovery blocks are moved to the end of D*.

With ``mark_checked`` the Proposer is shown which objects of the target class were already
checked (seen up close, not the target; ``get_jax.search.checked``): their pixels move to the
``checked_<class>`` histogram class, and are painted grey in the image a vision-language model
gets.

Every decision's inputs are kept in the ``dout.sequence`` format (:meth:`ReasoningSearch.sequence`)
so real episodes can be replayed by the DoUT experiments.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from get_jax.dout import segment_inputs
from get_jax.dout.advisory import AdvisoryInputs
from get_jax.dout.evaluator import Evaluator
from get_jax.dout.loop import LoopConfig, dout_decide
from get_jax.dout.protocol import FeedbackMemory, Proposer, ProposerObservation
from get_jax.dout.protocol import Task as ProposerTask
from get_jax.dout.sequence import DecisionSequence
from get_jax.perception import panorama as pano
from get_jax.perception import render as pano_render
from get_jax.planning.local_target import LocalTargetPlanner
from get_jax.search import checked as checked_mod
from get_jax.search.strategy import REASONING, Decision, SearchTask, StepContext


class ReasoningSearch:
    """DoUT decisions turned into local targets.

    Args:
      proposer, evaluator: the DoUT pair (``dout.factory.make_proposer``, ``Evaluator``).
      local_target: ``LocalTargetPlanner`` (``planner.local_target`` config).
      loop_config: bounds of one decision (retries, budget).
      send_image: encode the labelled panorama for the proposer (vision-language models); the
        simulated proposer does not need it.
      render_cfg: the perception config's ``render`` node (size, format) when sending images.
      memory_size: Evaluator rankings kept in the feedback memory.
      mark_checked: show the Proposer the checked objects (module docstring).
      checked_match_m: a detection this close to a checked position is that object.
    """

    def __init__(
        self,
        proposer: Proposer,
        evaluator: Evaluator,
        local_target: LocalTargetPlanner,
        loop_config: LoopConfig | None = None,
        send_image: bool = False,
        render_cfg: Any = None,
        memory_size: int = 3,
        mark_checked: bool = True,
        checked_match_m: float = 2.5,
    ):
        self.proposer = proposer
        self.evaluator = evaluator
        self.local_target = local_target
        self.loop_config = loop_config if loop_config is not None else LoopConfig()
        self.send_image = bool(send_image)
        self.render_cfg = render_cfg
        # the image a VLM is sent is render_cfg.out_height_px rows (the proposer's class rows
        # are counted in them); 768 (perception's default) without a render config
        self.image_height_px = 768 if render_cfg is None else int(render_cfg.out_height_px)
        self.memory_size = int(memory_size)
        self.mark_checked = bool(mark_checked)
        self.checked_match_m = float(checked_match_m)
        self.class_names: tuple[str, ...] | None = None  # the Proposer's (checked class last)
        self.memory = FeedbackMemory(max_evaluations=self.memory_size)
        self.prev_heading_rad: float | None = None
        self.rows: list[dict[str, Any]] = []
        self.task: SearchTask | None = None

    def reset(self, task: SearchTask) -> None:
        """A new episode. The feedback memory is kept (in-context learning across tasks)."""
        self.task = task
        self.prev_heading_rad = None
        self.rows = []
        self.class_names = None

    def proposer_task(self) -> ProposerTask:
        t = self.task
        assert t is not None, "reset() first"
        desc = t.description or f"Find the target {t.noun} {t.instance_name}."
        return ProposerTask(target=t.noun, description=desc, instance=t.instance_name or None)

    def decide(self, ctx: StepContext) -> Decision:
        """One DoUT decision and its local target; ``goal_xy_m`` is None when every ranked
        direction is blocked (a stall the caller may answer with coverage)."""
        maps = ctx.maps
        seg = maps.segments
        assert seg is not None, "integrate an observation first"
        yaw = float(ctx.pose_xy_yaw[2])
        prev = segment_inputs.previous_heading(self.prev_heading_rad, yaw)
        hist, names, rgb, n_checked = self._marked(ctx)
        self.class_names = names
        rows = np.asarray(
            pano.segment_class_rows(maps.pano_spec, np.asarray(ctx.observation.panorama_mask),
                                    maps.n_classes), np.float32,
        ) * (self.image_height_px / maps.pano_spec.height_px)  # fmt: skip
        rows = np.pad(rows, ((0, 0), (0, hist.shape[1] - rows.shape[1])))  # marks: no rows
        image = None
        if self.send_image:
            rc = self.render_cfg
            image = pano_render.render_for_vlm(
                rgb, maps.pano_spec, rc.out_width_px, rc.out_height_px, rc.fmt, rc.quality
            )
        pobs = ProposerObservation(
            num_segments=maps.n_segments,
            image=image,
            class_histogram=hist,
            class_names=names,
            class_rows_px=rows,
            obstacle_distance_m=seg.obstacle_distance_m,
            decision_id=ctx.decision_index,
        )
        inputs = seg.advisory.replace(prev_heading_rad=np.float32(prev))
        res = dout_decide(
            self.proposer,
            self.evaluator,
            self.proposer_task(),
            pobs,
            inputs,
            self.memory,
            self.loop_config,
        )
        ranking = np.asarray(res.ranking, np.int64)
        if ctx.blocked_segments:
            keep = [int(i) for i in ranking if int(i) not in ctx.blocked_segments]
            ranking = np.asarray(keep + [int(i) for i in ranking if int(i) in ctx.blocked_segments])
        choice = self.local_target.select(
            ranking, seg.segment_yaw_rad, np.asarray(ctx.pose_xy_yaw, np.float32), maps.local,
            maps.clearance_grid(),
        )  # fmt: skip
        self.rows.append({"class_histogram": hist, **inputs.values})
        rec = res.record
        record = {
            "dout": rec.to_dict(),
            "local_target": {
                "found": choice.found,
                "reason": choice.reason,
                "target_xy_m": choice.target_xy_m.tolist(),
                "rank": choice.rank,
                "segment": choice.segment,
                "distance_m": choice.distance_m,
            },
            "blocked_segments": sorted(ctx.blocked_segments),
        }
        if self.mark_checked:
            record["checked_columns"] = n_checked
        goal = None
        if choice.found:
            goal = choice.target_xy_m
            self.prev_heading_rad = segment_inputs.heading_of(
                seg.segment_yaw_rad, choice.segment, choice.angle_offset_rad
            )
        return Decision(
            mode=REASONING,
            goal_xy_m=goal,
            llm=True,
            calls=rec.calls,
            retries=rec.retries,
            prompt_tokens=rec.prompt_tokens,
            completion_tokens=rec.completion_tokens,
            proposer_latency_ms=rec.proposer_latency_ms,
            record=record,
        )

    def _marked(self, ctx: StepContext) -> tuple[np.ndarray, tuple[str, ...], np.ndarray, int]:
        """The Proposer's class histogram (N, K + marks), class names, panorama image and the
        number of checked columns: with ``mark_checked`` the checked objects marked (class
        ``checked_<target>``)."""
        maps, obs = ctx.maps, ctx.observation
        hist, names, rgb = maps.segments.class_histogram, tuple(maps.class_names), obs.panorama_rgb
        cls = ctx.task.target_class
        if cls not in names or maps.T_world_camera is None:
            return hist, names, rgb, 0
        cid = names.index(cls)
        n_checked = 0
        if self.mark_checked:
            mask = np.asarray(obs.panorama_mask)
            cols = checked_mod.checked_columns(
                mask.shape[1], maps.T_world_camera, obs.detections, cls, ctx.checked_xy_m,
                0.5 * ctx.task.size_m, self.checked_match_m,
            )  # fmt: skip
            hist = checked_mod.split_histogram(
                hist, mask, pano.column_segments(maps.pano_spec), cols, cid
            )
            if self.send_image:
                rgb = checked_mod.paint_checked(rgb, mask, cols, cid)
            names, n_checked = names + (checked_mod.checked_class_name(cls),), int(cols.sum())
        return hist, names, rgb, n_checked

    def sequence(self, class_names: tuple[str, ...], source: str) -> DecisionSequence | None:
        """This episode's decision inputs in the ``dout.sequence`` format (None if none).
        ``class_names`` are the map's; the checked class is appended when it was shown."""
        if not self.rows:
            return None
        if self.class_names is not None:
            class_names = self.class_names
        t = self.task
        pt = self.proposer_task()
        names = [k for k in self.rows[0] if k != "class_histogram"]  # the advisory inputs
        st = lambda k: np.stack([r[k] for r in self.rows]).astype(np.float32)  # noqa: E731
        return DecisionSequence(
            class_histogram=st("class_histogram"),
            inputs=AdvisoryInputs({k: st(k) for k in names}),
            task_index=np.zeros(len(self.rows), np.int32),
            class_names=tuple(class_names),
            tasks=(pt,),
            synthetic=False,
            source=f"{source}; target {t.instance_name if t else ''}",
        )
