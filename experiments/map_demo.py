"""Map demo: a semantic octomap of the analytic demo yard (the first main job, kept as an example).

This builds a semantic octomap from LiDAR scans of the labelled
analytic demo scene (``get_jax.sim.analytic``) along a short drive, then writes to the Hydra
output folder: ``map_stats.json`` (voxel and block counts, per-class voxel counts, timings),
``map_topdown.png`` (top-down labels beside the obstacle map of the robot's height band) and,
with ``demo.save_map``, ``map.gjo`` (``get_jax.mapping.octomap_io``). It prints where they are.

    python -m experiments.map_demo                       # the embedded default
    python -m experiments.map_demo demo.n_scans=3 octomap.spec.resolution_m=0.2
"""

from __future__ import annotations

import io
import json
import time
from pathlib import Path

import hydra
import numpy as np
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig, OmegaConf

from get_jax.io import atomic_write_bytes, atomic_write_text
from get_jax.jax_setup import enable_compilation_cache
from get_jax.mapping import octomap as om
from get_jax.mapping import octomap_io
from get_jax.mapping import octomap_query as q
from get_jax.mapping.grid2d import FREE, OCCUPIED
from get_jax.sim.analytic import demo_scene, scan

# absolute, so the installed console script finds the configs from any directory
CONFIGS = str(Path(__file__).resolve().parents[1] / "configs")

SCENES = {"demo_yard": demo_scene}


def build_map(cfg: DictConfig) -> tuple[om.SemanticOctoMap, dict]:
    """Integrate ``cfg.demo.n_scans`` scans along the configured drive; returns map and stats."""
    spec, params = om.config_to_spec_params(OmegaConf.to_container(cfg.octomap, resolve=True))
    d = cfg.demo
    if d.scene not in SCENES:
        raise ValueError(f"unknown demo.scene {d.scene!r}; known: {sorted(SCENES)}")
    scene = SCENES[d.scene]()
    if spec.n_classes != len(scene.class_names):
        raise ValueError(
            f"octomap.spec.n_classes={spec.n_classes} but scene {d.scene!r} has "
            f"{len(scene.class_names)} classes {scene.class_names}"
        )
    m = om.SemanticOctoMap(spec, params)
    start, end = np.asarray(d.start_xy_m, float), np.asarray(d.end_xy_m, float)
    heading = float(np.arctan2(*(end - start)[::-1]))
    n_points, times = 0, []
    for i in range(d.n_scans):
        xy = start + (end - start) * (i / max(d.n_scans - 1, 1))
        origin = np.array([xy[0], xy[1], d.sensor_height_m])
        pts, lab = scan(
            scene,
            origin,
            n_az=d.lidar.n_az,
            n_el=d.lidar.n_el,
            el_min_rad=np.deg2rad(d.lidar.el_min_deg),
            el_max_rad=np.deg2rad(d.lidar.el_max_deg),
            max_range_m=d.lidar.max_range_m,
            yaw_rad=heading + 0.013 * i,
        )
        t0 = time.perf_counter()
        m.insert(pts.astype(np.float32), origin, lab)
        m.state.log_odds.block_until_ready()
        times.append((time.perf_counter() - t0) * 1e3)
        n_points += len(pts)
    keys, lo, h = q.export_voxels(spec, params, m.state)
    occ = lo > 0
    labels = np.argmax(h, axis=1)
    stats = {
        "scene": d.scene,
        "class_names": list(scene.class_names),
        "n_scans": int(m.state.n_scans),
        "n_points": int(n_points),
        "resolution_m": spec.resolution_m,
        "extent_m": list(spec.extent_m),
        "known_voxels": int(len(lo)),
        "occupied_voxels": int(occ.sum()),
        "free_voxels": int((~occ).sum()),
        "occupied_voxels_per_class": {
            name: int(np.sum(occ & (labels == k))) for k, name in enumerate(scene.class_names)
        },
        "blocks_allocated": int(spec.capacity_blocks - int(m.state.n_free)),
        "blocks_pruned": int(np.sum(np.asarray(m.state.pages) == om.PRUNED_BLOCK)),
        "capacity_blocks": spec.capacity_blocks,
        "pool_bytes": int(spec.capacity_blocks * spec.bytes_per_block),
        "insert_ms": times,
        "insert_ms_median_warm": float(np.median(times[1:])) if len(times) > 1 else times[0],
    }
    return m, stats


def topdown_png(m: om.SemanticOctoMap, band_m, class_names) -> bytes:
    """PNG bytes: top-down label map (left) and obstacle map of the height band (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.colors import ListedColormap

    lab = q.label_map(m.spec, m.params, m.state)
    obst = q.obstacle_map(m.spec, m.params, m.state, tuple(band_m))
    o, r = np.asarray(lab.origin_xy_m), lab.resolution_m
    nx, ny = lab.values.shape
    extent = (o[0], o[0] + nx * r, o[1], o[1] + ny * r)
    fig, ax = plt.subplots(1, 2, figsize=(12, 5), constrained_layout=True)
    k = len(class_names)
    colours = plt.get_cmap("tab10")(np.arange(k) % 10)
    cmap = ListedColormap(np.vstack([[0.92, 0.92, 0.92, 1.0], colours]))
    ax[0].imshow(
        np.asarray(lab.values).T + 1,
        origin="lower",
        extent=extent,
        cmap=cmap,
        vmin=0,
        vmax=k,
        interpolation="nearest",
    )
    ax[0].set_title("top-down labels (grey: none)")
    handles = [plt.Rectangle((0, 0), 1, 1, color=colours[i]) for i in range(k)]
    ax[0].legend(handles, class_names, loc="upper right", fontsize=8)
    v = np.asarray(obst.values).T
    img = np.where(v == OCCUPIED, 0.0, np.where(v == FREE, 1.0, 0.6))
    ax[1].imshow(
        img, origin="lower", extent=extent, cmap="gray", vmin=0, vmax=1, interpolation="nearest"
    )
    ax[1].set_title(f"occupancy, band {band_m[0]}-{band_m[1]} m (black occ, white free)")
    for a in ax:
        a.set_xlabel("x [m]")
        a.set_ylabel("y [m]")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    return buf.getvalue()


def run(cfg: DictConfig, out_dir: Path) -> dict:
    """Build the map and write the outputs into ``out_dir``; returns the stats."""
    m, stats = build_map(cfg)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {
        "stats": out_dir / "map_stats.json",
        "png": out_dir / "map_topdown.png",
    }
    atomic_write_bytes(paths["png"], topdown_png(m, list(cfg.demo.band_m), stats["class_names"]))
    if cfg.demo.save_map:
        paths["map"] = octomap_io.save(out_dir / "map.gjo", m.spec, m.params, m.state)
    stats["outputs"] = {k: str(v) for k, v in paths.items()}
    atomic_write_text(paths["stats"], json.dumps(stats, indent=2))
    return stats


@hydra.main(config_path=CONFIGS, config_name="map_demo", version_base="1.3")
def main(cfg: DictConfig) -> None:
    enable_compilation_cache()
    out_dir = Path(HydraConfig.get().runtime.output_dir)
    stats = run(cfg, out_dir)
    print(
        f"semantic octomap of {stats['scene']}: {stats['n_scans']} scans, "
        f"{stats['n_points']} points, {stats['occupied_voxels']} occupied / "
        f"{stats['free_voxels']} free voxels, {stats['blocks_allocated']} blocks "
        f"({stats['blocks_pruned']} pruned), warm insert {stats['insert_ms_median_warm']:.1f} ms"
    )
    for k, v in stats["outputs"].items():
        print(f"  {k}: {v}")


if __name__ == "__main__":
    main()
