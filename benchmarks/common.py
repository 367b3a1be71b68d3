"""Timing and result files shared by all benchmarks.

Each result JSON has ``name``, ``ours_median_ms``, ``reference``, ``reference_median_ms`` and
``ratio`` (ours / reference, measured in the same run), plus ``details``. Bars are checked here
and reported as ``bar`` / ``passed``; benchmarks never assert.
"""

from __future__ import annotations

import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jax

from get_jax.io import atomic_write_text
from get_jax.jax_setup import enable_compilation_cache

ROOT = Path(__file__).resolve().parents[1]
OUT_DIR = Path(os.environ.get("GET_JAX_BENCH_DIR", ROOT / "outputs" / "bench"))
SHARED_DATA = ROOT.parent / "shared" / "data"


def setup() -> None:
    """Enable the persistent compilation cache (benchmarks measure warm jit)."""
    enable_compilation_cache(ROOT / ".jax_cache" / "bench")


def time_ms(
    fn: Callable[[], Any], runs: int = 7, warmup: int = 2, block: bool = True
) -> list[float]:
    """Wall times in ms of ``fn()`` over ``runs`` calls after ``warmup`` calls.

    With ``block`` the result is passed to ``jax.block_until_ready`` so async dispatch is timed.
    """
    for _ in range(warmup):
        out = fn()
        if block:
            jax.block_until_ready(out)
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        out = fn()
        if block:
            jax.block_until_ready(out)
        times.append((time.perf_counter() - t0) * 1e3)
    return times


def median(xs: list[float]) -> float:
    return float(statistics.median(xs))


def write_result(
    name: str,
    ours_ms: list[float],
    reference: str | None,
    reference_ms: list[float] | None,
    bar: str | None = None,
    passed: bool | None = None,
    **details: Any,
) -> dict[str, Any]:
    """Write ``outputs/bench/<name>.json`` and print a one-line summary. Returns the record."""
    ours = median(ours_ms)
    ref = median(reference_ms) if reference_ms else None
    record = {
        "name": name,
        "ours_median_ms": ours,
        "ours_ms": ours_ms,
        "reference": reference,
        "reference_median_ms": ref,
        "reference_ms": reference_ms,
        "ratio": (ours / ref) if ref else None,
        "bar": bar,
        "passed": passed,
        "details": details,
        "machine": {
            "platform": platform.platform(),
            "cpu_count": os.cpu_count(),
            "jax": jax.__version__,
            "backend": jax.default_backend(),
        },
        "unix_time": time.time(),
    }
    atomic_write_text(OUT_DIR / f"{name}.json", json.dumps(record, indent=2, default=float))
    ratio = f"{record['ratio']:.3f}" if record["ratio"] is not None else "-"
    ref_txt = f"{ref:.3f} ms ({reference})" if ref is not None else "-"
    print(
        f"[bench] {name}: ours {ours:.3f} ms, reference {ref_txt}, ratio {ratio}, "
        f"bar {bar or '-'}: {'PASS' if passed else 'FAIL' if passed is False else '-'}"
    )
    return record
