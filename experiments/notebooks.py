"""Execute the analysis notebooks (``make notebooks``) without writing into the repository.

    GET_RESULTS=outputs/paper/first_search python -m experiments.notebooks
    python -m experiments.notebooks analysis --out outputs/notebooks --results outputs/paper

Each of ``notebooks/analysis.ipynb`` and ``notebooks/ablation.ipynb`` runs top to bottom in the
project's own kernel (``nbclient``, a dev dependency) with the repository root as its working
directory; the executed copy goes to ``<out>/<name>.ipynb`` (default ``outputs/notebooks``)
and the report files each notebook builds to ``<out>/<name>_report/``. ``GET_RESULTS`` (or
``--results``; folders separated by ``os.pathsep``) may be relative: the notebooks resolve it
against the repository root, whatever directory a notebook server started in.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOKS = ("analysis", "ablation")


def execute(name: str, out: Path, timeout_s: int = 1800) -> Path:
    """Run ``notebooks/<name>.ipynb``; the executed copy is ``out/<name>.ipynb``."""
    import nbformat
    from nbclient import NotebookClient

    nb = nbformat.read(ROOT / "notebooks" / f"{name}.ipynb", as_version=4)
    os.environ.setdefault("GET_REPORT_OUT", str(out / f"{name}_report"))
    NotebookClient(nb, timeout=timeout_s, kernel_name="python3",
                   resources={"metadata": {"path": str(ROOT)}}).execute()  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    path = out / f"{name}.ipynb"
    nbformat.write(nb, path)
    return path


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("names", nargs="*", help=f"notebooks to run (default: {', '.join(NOTEBOOKS)})")
    ap.add_argument("--out", type=Path, default=ROOT / "outputs" / "notebooks")
    ap.add_argument("--results", help="GET_RESULTS for the notebooks (default: the environment's)")
    args = ap.parse_args(argv)
    bad = [n for n in args.names if n not in NOTEBOOKS]
    if bad:
        ap.error(f"unknown notebooks {bad}; there are {list(NOTEBOOKS)}")
    if args.results:
        os.environ["GET_RESULTS"] = args.results
    out = args.out if args.out.is_absolute() else Path.cwd() / args.out
    for name in args.names or NOTEBOOKS:
        saved = os.environ.get("GET_REPORT_OUT")
        try:
            print(f"executed {execute(name, out)}")
        finally:
            if saved is None:
                os.environ.pop("GET_REPORT_OUT", None)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
