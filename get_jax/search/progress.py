"""Exploration progress of reasoning search, read per metre driven (GET's wandering stall).

Reasoning search can wander: the proposer keeps ranking directions that lead back over ground
the robot has mapped and driven (the paper's "unnecessary wandering within local regions").
:class:`ExplorationProgress` measures it along the distance driven, so that 3 m corridors and
the open campus are judged alike:

- **mapped gain**: newly mapped area (``maps.known_area_m2``, m²) per metre driven over the last
  ``window_m`` of reasoning decisions;
- **revisit share**: the share of the last ``window_m`` driven that ran through path cells
  (``cell_m`` squares) the robot first drove through more than ``revisit_after_m`` of driving
  earlier (coming back down an aisle right away is not a revisit; crossing the same junction
  again after a loop is).

``wandering()`` is true when the mapped gain is below ``min_gain_m2_per_m`` or the revisit share
reaches ``max_revisit_share``. Distances are straight lines between the poses it is given, m.
"""

from __future__ import annotations

import collections
import math

import numpy as np


class ExplorationProgress:
    """See the module docstring. ``update(xy)`` each cycle, ``record(area)`` per decision."""

    def __init__(
        self,
        window_m: float = 40.0,
        min_gain_m2_per_m: float = 2.0,
        cell_m: float = 5.0,
        revisit_after_m: float = 30.0,
        max_revisit_share: float = 1.0,
    ):
        if not (window_m > 0 and cell_m > 0 and revisit_after_m >= 0):
            raise ValueError(
                f"window_m and cell_m must be > 0 and revisit_after_m >= 0, got {window_m}, "
                f"{cell_m}, {revisit_after_m}"
            )
        self.window_m = float(window_m)
        self.min_gain_m2_per_m = float(min_gain_m2_per_m)
        self.cell_m = float(cell_m)
        self.revisit_after_m = float(revisit_after_m)
        self.max_revisit_share = float(max_revisit_share)
        self.odometer_m = 0.0
        self.last_xy: np.ndarray | None = None
        self.first_visit_m: dict[tuple[int, int], float] = {}  # path cell -> odometer at entry
        self.reset_window()

    def reset_window(self) -> None:
        """Forget the measurement window (after a stall was answered); the path cells stay."""
        self.window_start_m = self.odometer_m
        self.areas: list[tuple[float, float]] = []  # (odometer m, mapped m²) per decision
        self.steps: collections.deque[tuple[float, float, bool]] = collections.deque()

    def update(self, xy_m: np.ndarray) -> None:
        """The robot is at ``xy_m`` (2,): extend the odometer and the path cells."""
        xy = np.asarray(xy_m, np.float64)[:2]
        if not np.all(np.isfinite(xy)):
            raise ValueError(f"robot position must be finite, got {xy.tolist()}")
        step = 0.0 if self.last_xy is None else float(np.hypot(*(xy - self.last_xy)))
        self.last_xy = xy
        self.odometer_m += step
        cell = (math.floor(xy[0] / self.cell_m), math.floor(xy[1] / self.cell_m))
        first = self.first_visit_m.setdefault(cell, self.odometer_m)
        if step > 0:
            revisit = self.odometer_m - first > self.revisit_after_m
            self.steps.append((self.odometer_m, step, revisit))  # (odometer m, step m, revisit)
            while self.steps and self.steps[0][0] < self.odometer_m - 2 * self.window_m:
                self.steps.popleft()

    def record(self, mapped_area_m2: float) -> None:
        """A reasoning decision with the map's mapped area now, m²."""
        self.areas.append((self.odometer_m, float(mapped_area_m2)))
        while len(self.areas) > 2 and self.areas[1][0] <= self.odometer_m - self.window_m:
            self.areas.pop(0)  # the newest entry a full window back is all gain_rate needs

    def gain_rate_m2_per_m(self) -> float | None:
        """Mapped m² gained per metre over the last ``window_m`` of decisions (None: not yet
        driven that far since the window was reset)."""
        if not self.areas:
            return None
        d_now, a_now = self.areas[-1]
        for d, a in reversed(self.areas[:-1]):
            if d_now - d >= self.window_m:
                return (a_now - a) / (d_now - d)
        return None

    def revisit_share(self) -> float | None:
        """Share of the last ``window_m`` driven through revisited path cells (None: not yet
        driven that far since the window was reset)."""
        if self.odometer_m - self.window_start_m < self.window_m:
            return None
        start = self.odometer_m - self.window_m
        total = again = 0.0
        for d, step, revisit in reversed(self.steps):
            if d <= start:
                break
            part = min(step, d - start)
            total += part
            again += part * revisit
        return again / total if total > 0 else None

    def wandering(self) -> tuple[bool, dict[str, float]]:
        """(stall?, the measured values) over the current window."""
        rate, share = self.gain_rate_m2_per_m(), self.revisit_share()
        values = {}
        if rate is not None:
            values["mapped_gain_m2_per_m"] = round(rate, 3)
        if share is not None:
            values["revisit_share"] = round(share, 3)
        low_gain = rate is not None and rate < self.min_gain_m2_per_m
        revisiting = share is not None and share >= self.max_revisit_share
        return low_gain or revisiting, values
