"""A trivial Hydra job for the launcher tests: writes ``result.json`` into its run folder.

Run from the tests with ``--multirun x=1,2 hydra/launcher=<option>`` and
``hydra.searchpath=[file://<repo>/configs]`` so the project's launcher and logger configs apply.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from experiments.logger import make_logger
from get_jax.io import atomic_write_text


@hydra.main(version_base="1.3", config_path="conf", config_name="tiny")
def main(cfg: DictConfig) -> float:
    hc = HydraConfig.get()
    run_dir = Path(hc.runtime.output_dir)
    resolved = OmegaConf.to_container(cfg, resolve=True)
    y = float(cfg.x) ** 2
    with make_logger(cfg.logger, run_dir, resolved) as log:
        log.log({"y": y}, step=0)
        log.summary({"y": y})
    result = {
        "x": cfg.x,
        "y": y,
        "pid": os.getpid(),
        "launcher": hc.runtime.choices.get("hydra/launcher"),
    }
    atomic_write_text(run_dir / "result.json", json.dumps(result))
    return y


if __name__ == "__main__":
    main()
