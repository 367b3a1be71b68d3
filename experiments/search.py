"""Main job (``make demo``, ``get-search``): GET search episodes in the simulator.

The default is one reasoning-search episode of GET in the campus scene with the simulated
proposer and the paper's weights (``configs/config.yaml``). Outputs go to the Hydra run folder
(``outputs/<date>/<time>/``): ``episodes.jsonl``, ``summary.json``, a top-down PNG and the
per-decision records of each episode (see ``get_jax.sim.runner``).

    python -m experiments.search                                  # the embedded default
    python -m experiments.search scene=buildings                  # find classroom in Scene 2
    python -m experiments.search method=frontier_tsp              # a baseline
    python -m experiments.search run.seeds=[0,1,2] run.episodes=4 # repeated search
    python -m experiments.search proposer=gpt-4o-mini             # a real model (needs its key)
    python -m experiments.search -m method=get,frontier_nearest   # a sweep (joblib launcher)
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from experiments.startup import check_or_exit, precheck
from get_jax.jax_setup import enable_compilation_cache

# absolute, so the installed console script finds the configs from any directory
CONFIGS = str(Path(__file__).resolve().parents[1] / "configs")


def _progress_logger(total_episodes: int) -> Any:
    """The runner's progress callback: lines through ``logging`` (Hydra writes them into the
    job's log) with the job's swept values, "job k of N", the episode count, elapsed and
    remaining time (``experiments.progress``)."""
    from experiments.progress import Progress

    prog = Progress(total_episodes, "episode", logging.getLogger("experiments.search"))

    def progress(info: dict[str, Any]) -> None:
        if "kept_episodes" in info:  # run.resume: an earlier sitting's episodes
            prog.keep(info["kept_episodes"])
            prog.log.info("%s %d episodes kept from an earlier sitting", prog.prefix,
                          info["kept_episodes"])  # fmt: skip
            return
        fields = [str(info.get("label", "episode"))]
        for key, fmt in (
            ("time_s", "sim {:.0f} s"),
            ("path_length_m", "path {:.0f} m"),
            ("decisions", "{} decisions"),
            ("mode", "mode {}"),
            ("explored_fraction", "explored {:.0%}"),
        ):
            if info.get(key) is not None:
                fields.append(fmt.format(info[key]))
        if info.get("event"):
            fields.append(str(info["event"]))
        prog.update("  ".join(fields), finished=bool(info.get("done")))

    return progress


def run(cfg: DictConfig, output_dir: Path) -> dict[str, Any]:
    """Run the composed config's episodes into ``output_dir``; returns the summary."""
    from experiments.logger import log_search_run, make_logger
    from get_jax.sim.runner import run_from_config

    resolved = OmegaConf.to_container(cfg, resolve=True)
    logger = make_logger(cfg.logger, output_dir, resolved)
    try:
        runc = cfg.get("run") or {}
        total = len(list(runc.get("seeds") or [0])) * int(runc.get("episodes", 1))
        summary = run_from_config(cfg, output_dir, progress=_progress_logger(total))
        log_search_run(logger, summary, Path(output_dir))
    finally:
        logger.close()
    return summary


def _print_summary(summary: dict[str, Any]) -> None:
    print("\n== episode metrics")
    for rec in summary.get("records", []):
        keys = ("success", "failure_cause", "path_length_m", "time_s", "spl", "collisions")
        keys += ("decisions", "model_calls", "sim_speed_x")
        print("  " + ", ".join(f"{k}={rec[k]}" for k in keys if k in rec))
    outputs = summary.get("outputs", {})
    print(f"\noutputs in {outputs.get('dir')}")
    for key in ("episodes_jsonl", "png"):
        if outputs.get(key):
            print(f"  {key}: {outputs[key]}")


@hydra.main(config_path=CONFIGS, config_name="config", version_base="1.3")
def _hydra_main(cfg: DictConfig) -> None:
    check_or_exit("get-search", cfg)  # every job of a multirun too
    enable_compilation_cache()
    out = Path(HydraConfig.get().runtime.output_dir)
    try:
        summary = run(cfg, out)
    except (ValueError, KeyError, FileNotFoundError, RuntimeError) as e:
        # Start-up failures (a proposer without its key, a bad config) end the job cleanly.
        print(f"get-search: {e}", file=sys.stderr)
        raise SystemExit(2) from e
    _print_summary(summary)


def main() -> None:
    """Console-script entry point (``get-search``): the config is checked before Hydra makes the
    run folder (``experiments.startup``: exit 2 and one line on stderr for a bad value)."""
    precheck("get-search", CONFIGS, "config")
    _hydra_main()


if __name__ == "__main__":
    main()
