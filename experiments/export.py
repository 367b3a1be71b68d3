"""``get-export``: write the robot runtime's export bundle (``get_jax.runtime.bundle``).

Composes ``configs/get_export.yaml``: the main job's config (``configs/config.yaml``, every
override as for ``get-search``) plus the typed ``export`` group
(:class:`get_jax.runtime.bundle.ExportConfig`, listed by ``get-export --help``), checks it at
start-up like the main job (exit 2 and one line), takes the world rectangle from the scene
config (or a given world JSON), serialises the per-cycle kernels with ``jax.export`` and prints
the bundle's path and manifest summary.

    get-export export.out=bundles/small scene=small
    get-export export.out=bundles/campus export.platforms=[cpu]                 # CPU only
    get-export export.out=bundles/campus export.task_maps=outputs/.../task_maps_seed0.json \
        export.overwrite=true
    get-export export.out=bundles/robot export.world=my_site.json \
        search.map.point_buckets=[32768,65536]

``export.world`` is a JSON file ``{origin_xy_m, size_m, class_names, identify_range_m,
success_radius_m}``; without it the scene's rectangle (``scene.size_x_m``/``size_y_m`` at the
origin, its class names, the detector's identification range, the scene's success radius).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import hydra
from hydra.utils import to_absolute_path
from omegaconf import DictConfig, OmegaConf


def run(cfg: DictConfig) -> Path:
    """Export the bundle that ``cfg`` (``configs/get_export.yaml`` composed) describes."""
    from get_jax.runtime import bundle as B

    resolved = OmegaConf.to_container(cfg, resolve=True)
    opts = B.ExportConfig(**resolved.pop("export"))
    out = Path(to_absolute_path(opts.out))
    if opts.world:
        world = json.loads(Path(to_absolute_path(opts.world)).read_text())
    else:
        world = B.world_from_config(resolved)
    tm = Path(to_absolute_path(opts.task_maps)) if opts.task_maps else None
    path = B.export_bundle(
        resolved, out, world, task_maps_path=tm, platforms=opts.platforms,
        overwrite=opts.overwrite,
    )  # fmt: skip
    manifest = B.verify_bundle(path)
    print(f"bundle: {path}")
    print(B.summary(manifest))
    return path


# absolute: Hydra resolves a relative path against the package when the module is imported
# (the console script), where ``configs`` is no package
CONFIGS = str(Path(__file__).resolve().parents[1] / "configs")


CONFIG_NAME = "get_export"


@hydra.main(config_path=CONFIGS, config_name=CONFIG_NAME, version_base="1.3")
def _hydra_main(cfg: DictConfig) -> None:
    from experiments.startup import check_or_exit
    from get_jax.runtime.bundle import BundleError

    check_or_exit("get-export", cfg)
    try:
        run(cfg)
    except (ValueError, KeyError, FileNotFoundError, BundleError) as e:
        print(f"get-export: {e}", file=sys.stderr)
        raise SystemExit(2) from e


def main() -> None:
    """Console-script entry point (``get-export``)."""
    from experiments.startup import precheck

    precheck("get-export", CONFIGS, CONFIG_NAME)
    _hydra_main()


if __name__ == "__main__":
    main()
