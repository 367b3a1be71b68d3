"""The Evaluator and the simulated proposer fed by the perception module's own kernels."""

import numpy as np

from get_jax.dout.advisory import AdvisoryInputs
from get_jax.dout.evaluator import Evaluator
from get_jax.dout.loop import LoopConfig, dout_decide
from get_jax.dout.protocol import FeedbackMemory, ProposerObservation, Task
from get_jax.dout.simulated import SimulatedProposer, SimulatedProposerConfig
from get_jax.perception.panorama import (
    PanoramaParams,
    PanoramaSpec,
    column_segments,
    segment_class_histogram,
    segment_directions_world,
    segment_obstacle_distance,
)

N = 11


def test_decision_from_perception_outputs():
    spec = PanoramaSpec(width_px=220, height_px=60, n_segments=N)
    yaw = 0.3
    # A wall 0.4 m straight ahead (segment D5), points in the robot's height band.
    ahead = np.array([np.cos(yaw), np.sin(yaw)])
    side = np.array([-np.sin(yaw), np.cos(yaw)])
    pts = [0.4 * ahead + s * side for s in np.linspace(-0.05, 0.05, 5)]
    points = np.array([[p[0], p[1], z] for p in pts for z in (0.2, 0.5)], np.float32)
    d = np.asarray(
        segment_obstacle_distance(
            spec,
            PanoramaParams(),
            np.zeros(2, np.float32),
            yaw,
            points,
            None,
            np.array([0.0, 1.0], np.float32),
        )
    )
    assert np.isclose(d[5], 0.4, atol=0.01) and np.isinf(np.delete(d, 5)).all()
    # Vehicles visible in D5 and D6, road elsewhere.
    mask = np.zeros((60, 220), np.int32)
    seg_of_col = column_segments(spec)
    mask[:, (seg_of_col == 5) | (seg_of_col == 6)] = 1
    hist = np.asarray(segment_class_histogram(spec, mask, n_classes=2))
    theta = np.asarray(segment_directions_world(spec, yaw))
    proposer = SimulatedProposer(
        SimulatedProposerConfig(
            score_noise=0.0, distance_noise=0.0, format_error_rate=0.0, w0=(-1.0, 0.0, 0.0)
        )
    )
    obs = ProposerObservation(
        N, class_histogram=hist, class_names=("road", "vehicle"), obstacle_distance_m=d
    )
    seg = AdvisoryInputs.of(
        obstacle_distance_m=d,
        cover_area_m2=np.full(N, 10.0, np.float32),
        overlap_area_m2=np.zeros(N, np.float32),
        segment_yaw_rad=theta,
        prev_heading_rad=yaw,
    )
    res = dout_decide(
        proposer,
        Evaluator(),
        Task("vehicle", "Find the target vehicle."),
        obs,
        seg,
        FeedbackMemory(),
        LoopConfig(),
    )
    rec = res.record
    assert set(rec.propositions[:2]) == {5, 6}  # the proposer goes for the vehicles
    assert res.ranking[0] == 6  # the Evaluator steers away from the wall in D5
    assert rec.evaluation["safety"][5] > 0 and rec.evaluation["turn"][5] < 1e-5
