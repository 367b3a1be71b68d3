"""Run every benchmark (each in its own process) or those named on the command line.

``python -m benchmarks.run [name-substring ...]``; results land in ``outputs/bench/``.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent


def main(argv: list[str]) -> int:
    modules = sorted(p.stem for p in HERE.glob("bench_*.py"))
    if argv:
        modules = [m for m in modules if any(a in m for a in argv)]
    if not modules:
        print(f"no benchmark matches {argv}", file=sys.stderr)
        return 2
    failed = []
    for m in modules:
        print(f"== {m}", flush=True)
        rc = subprocess.call([sys.executable, "-m", f"benchmarks.{m}"], cwd=HERE.parent)
        if rc != 0:
            failed.append(m)
    if failed:
        print(f"benchmarks that crashed: {failed}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
