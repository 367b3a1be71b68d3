"""ExplorationProgress: mapped gain and revisit share per metre driven, on hand-made paths."""

from __future__ import annotations

import numpy as np
import pytest

from get_jax.search.progress import ExplorationProgress


def drive(p: ExplorationProgress, pts, area_per_m: float = 0.0) -> None:
    """Feed the path ``pts`` (K, 2) in 1 m steps, one decision per point."""
    for x, y in pts:
        p.update(np.array([x, y]))
        p.record(area_per_m * p.odometer_m)


def line(a, b, step_m=1.0):
    a, b = np.asarray(a, float), np.asarray(b, float)
    n = max(int(round(np.hypot(*(b - a)) / step_m)), 1)
    return [a + (b - a) * k / n for k in range(1, n + 1)]


def test_straight_new_ground_is_progress_and_a_loop_is_wandering():
    p = ExplorationProgress(window_m=20.0, min_gain_m2_per_m=2.0, cell_m=5.0,
                            revisit_after_m=30.0, max_revisit_share=0.7)  # fmt: skip
    drive(p, [np.zeros(2)] + line((0, 0), (60, 0)), area_per_m=5.0)
    wandering, v = p.wandering()
    assert not wandering and v["revisit_share"] == 0.0
    assert v["mapped_gain_m2_per_m"] == pytest.approx(5.0)
    # a loop back over the first 20 m of road (first entered ~100 m of driving earlier)
    drive(p, line((60, 0), (60, 20)) + line((60, 20), (20, 20)) + line((20, 20), (20, 0))
          + line((20, 0), (0, 0)), area_per_m=5.0)  # fmt: skip
    wandering, v = p.wandering()
    assert wandering and v["revisit_share"] == pytest.approx(1.0)


def test_coming_back_down_an_aisle_right_away_is_not_a_revisit():
    p = ExplorationProgress(window_m=20.0, cell_m=5.0, revisit_after_m=30.0,
                            max_revisit_share=0.7, min_gain_m2_per_m=0.0)  # fmt: skip
    drive(p, [np.zeros(2)] + line((0, 0), (12, 0)) + line((12, 0), (0, 0)))
    assert p.revisit_share() == 0.0  # 24 m driven, every cell first entered < 30 m ago


def test_low_mapped_gain_is_wandering_and_nothing_is_judged_before_a_window():
    p = ExplorationProgress(window_m=10.0, min_gain_m2_per_m=2.0)
    drive(p, [np.zeros(2)] + line((0, 0), (8, 0)), area_per_m=1.0)
    assert p.gain_rate_m2_per_m() is None and p.revisit_share() is None
    assert p.wandering() == (False, {})
    drive(p, line((8, 0), (30, 0)), area_per_m=1.0)
    wandering, v = p.wandering()
    assert wandering and v["mapped_gain_m2_per_m"] == pytest.approx(1.0)
    p.reset_window()  # a stall was answered: judged again only after another window
    assert p.wandering() == (False, {})
    assert p.first_visit_m  # the path cells are kept


def test_bad_input_is_refused_and_memory_stays_bounded():
    with pytest.raises(ValueError, match="window_m"):
        ExplorationProgress(window_m=0.0)
    p = ExplorationProgress(window_m=5.0)
    p.update(np.zeros(2))
    with pytest.raises(ValueError, match="finite"):
        p.update(np.array([np.nan, 0.0]))
    assert p.odometer_m == 0.0  # the bad pose changed nothing
    drive(p, line((0, 0), (500, 0)))
    assert len(p.steps) <= 11 and len(p.areas) <= 12
