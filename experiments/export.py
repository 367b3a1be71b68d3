"""``get-export``: write the robot runtime's export bundle (``get_jax.runtime.bundle``).

Composes the main job's config (``configs/config.yaml``, every override as for ``get-search``),
takes the world rectangle from the scene config (or a given world JSON), serialises the
per-cycle kernels with ``jax.export`` and prints the bundle's path and manifest summary.

    get-export out=bundles/small scene=small
    get-export out=bundles/campus platforms=[cpu]                     # CPU only
    get-export out=bundles/campus task_maps=outputs/.../task_maps_seed0.json overwrite=true
    get-export out=bundles/robot world=my_site.json search.map.point_buckets=[32768,65536]

Export options (not config keys; ``key=value`` like the overrides):

- ``out``: the bundle folder (required; written atomically);
- ``platforms``: lowering platforms, default ``[cpu,cuda]``;
- ``world``: a JSON file ``{origin_xy_m, size_m, class_names, identify_range_m,
  success_radius_m}``; default: the scene's rectangle (``scene.size_x_m``/``size_y_m`` at the
  origin, its class names, the detector's identification range, the scene's success radius);
- ``task_maps``: a task-map store (``task_maps.json``) to copy into the bundle;
- ``overwrite``: replace an existing bundle folder (default false).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import hydra
from hydra.utils import to_absolute_path
from omegaconf import DictConfig, OmegaConf

OPTIONS = ("out", "platforms", "world", "task_maps", "overwrite")


def _as_bool(x: Any) -> bool:
    if isinstance(x, bool):
        return x
    if str(x).lower() in ("true", "1", "yes"):
        return True
    if str(x).lower() in ("false", "0", "no", "none", "null"):
        return False
    raise ValueError(f"overwrite must be true or false, got {x!r}")


def run(cfg: DictConfig) -> Path:
    """Export the bundle that ``cfg`` (with its ``export`` node of :data:`OPTIONS`) describes."""
    from get_jax.runtime import bundle as B

    resolved = OmegaConf.to_container(cfg, resolve=True)
    opts = dict(resolved.pop("export", None) or {})
    unknown = sorted(set(opts) - set(OPTIONS))
    if unknown:
        raise ValueError(f"unknown export options {unknown}; expected {list(OPTIONS)}")
    if not opts.get("out"):
        raise ValueError("say where the bundle goes: get-export out=<dir> ...")
    out = Path(to_absolute_path(str(opts["out"])))
    platforms = opts.get("platforms") or list(B.DEFAULT_PLATFORMS)
    if isinstance(platforms, str):
        platforms = [p.strip() for p in platforms.strip("[]").split(",") if p.strip()]
    if opts.get("world"):
        world_path = Path(to_absolute_path(str(opts["world"])))
        world = json.loads(world_path.read_text())
    else:
        world = B.world_from_config(resolved)
    tm = Path(to_absolute_path(str(opts["task_maps"]))) if opts.get("task_maps") else None
    path = B.export_bundle(
        resolved, out, world, task_maps_path=tm, platforms=tuple(platforms),
        overwrite=_as_bool(opts.get("overwrite", False)),
    )  # fmt: skip
    manifest = B.verify_bundle(path)
    print(f"bundle: {path}")
    print(B.summary(manifest))
    return path


# absolute: Hydra resolves a relative path against the package when the module is imported
# (the console script), where ``configs`` is no package
CONFIGS = str(Path(__file__).resolve().parents[1] / "configs")


@hydra.main(config_path=CONFIGS, config_name="config", version_base="1.3")
def _hydra_main(cfg: DictConfig) -> None:
    from get_jax.runtime.bundle import BundleError

    try:
        run(cfg)
    except (ValueError, KeyError, FileNotFoundError, BundleError) as e:
        print(f"get-export: {e}", file=sys.stderr)
        raise SystemExit(2) from e


def _export_overrides(argv: list[str]) -> list[str]:
    """``out=...`` etc. become ``+export.out=...`` (they are not keys of the main config)."""
    return [f"+export.{a}" if a.split("=", 1)[0] in OPTIONS and "=" in a else a for a in argv]


def main() -> None:
    """Console-script entry point (``get-export``)."""
    sys.argv = [sys.argv[0], *_export_overrides(sys.argv[1:])]
    _hydra_main()


if __name__ == "__main__":
    main()
