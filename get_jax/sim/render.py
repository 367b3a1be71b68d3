"""Top-down pictures of a scene: labels, roads, target, moving agents (and a robot path).

``python -m get_jax.sim.render --scene campus --seed 0 --out docs/img/campus.png`` writes the
picture in the docs (one world per scene). Image rows run from +y (top) to -y; columns along +x.
``--panorama`` writes the simulated camera's panorama from a random start instead.
"""

from __future__ import annotations

import argparse
import zlib
from pathlib import Path

import cv2
import numpy as np

from get_jax.io import atomic_write_bytes

PALETTE = {  # class name -> RGB
    "ground": (170, 165, 150),
    "road": (70, 70, 75),
    "sidewalk": (185, 180, 170),
    "lawn": (110, 170, 80),
    "parking": (120, 120, 130),
    "building": (205, 160, 120),
    "roof": (170, 100, 80),
    "vehicle": (40, 90, 200),
    "pedestrian": (230, 60, 160),
    "tree": (30, 110, 40),
    "corridor": (215, 205, 175),
    "walkway": (200, 190, 150),
    "floor": (225, 215, 190),
    "wall": (140, 135, 130),
    "pillar": (100, 95, 90),
    "door": (150, 80, 30),
    "door_sign": (250, 230, 40),
    "sign_building_A": (230, 40, 40),
    "sign_building_B": (40, 160, 230),
    "sign_building_C": (240, 150, 20),
    "sign_building_D": (150, 60, 220),
}


SHOW_THROUGH = (
    "door",
    "sign_building_A",
    "sign_building_B",
    "sign_building_C",
    "sign_building_D",
    "door_sign",
)  # drawn over what is above them, last wins


def class_colors(class_names: tuple[str, ...]) -> np.ndarray:
    """(K, 3) uint8 RGB per class (the palette above; a stable hash colour otherwise)."""
    out = np.zeros((len(class_names), 3), np.uint8)
    for k, name in enumerate(class_names):
        if name in PALETTE:
            out[k] = PALETTE[name]
        else:
            h = zlib.crc32(name.encode())
            out[k] = (64 + h % 192, 64 + (h >> 8) % 192, 64 + (h >> 16) % 192)
    return out


def top_down(
    scene,
    time_s: float = 0.0,
    task=None,
    path_xy_m: np.ndarray | None = None,
    roof: bool = False,
    pixel_m: float | None = None,
) -> np.ndarray:
    """(H, W, 3) uint8 RGB top-down picture.

    ``roof=False`` shows what is below roofs (corridors, rooms under a walkway roof); height
    shades the colour. ``pixel_m`` downsamples (default: the world resolution).
    """
    w = scene.world
    cls = w.top_class()
    top = w.top_height_m()
    if not roof:
        roof_id = w.class_names.index("roof") if "roof" in w.class_names else -1
        below = _top_below_roof(w, roof_id)
        cls = np.where(below[0] >= 0, below[0], cls)
        top = np.where(below[0] >= 0, below[1], top)
    # small but telling parts show through whatever lies above them
    cell = np.repeat(np.arange(cls.size), np.diff(w.cell_start))
    flat = cls.ravel().copy()
    for name in SHOW_THROUGH:
        if name in w.class_names:
            flat[cell[w.iv_class == w.class_names.index(name)]] = w.class_names.index(name)
    cls = flat.reshape(cls.shape)
    colors = class_colors(w.class_names).astype(np.float32)
    img = colors[cls]
    shade = 0.75 + 0.25 * np.clip(top / max(w.top_m, 1.0), 0, 1)
    img = img * shade[..., None]
    img = np.clip(img, 0, 255).astype(np.uint8)
    img = np.ascontiguousarray(np.flipud(img.transpose(1, 0, 2)))  # rows = +y down
    res = w.resolution_m

    def px(xy):
        xy = np.asarray(xy, np.float64)
        u = (xy[..., 0] - w.origin_xy_m[0]) / res
        v = img.shape[0] - (xy[..., 1] - w.origin_xy_m[1]) / res
        return np.stack([u, v], -1)

    bgr = np.ascontiguousarray(img[..., ::-1])
    if scene.agents.n:
        corners = scene.agents.footprint_corners(time_s)
        pcls = colors[scene.agents.class_id]
        for k in range(scene.agents.n):
            pts = np.round(px(corners[k])).astype(np.int32)
            col = tuple(int(c) for c in pcls[k][::-1])
            if scene.agents.kind[k] == 0:
                ctr = tuple(int(c) for c in np.round(pts.mean(0)))
                cv2.circle(bgr, ctr, max(2, int(0.5 / res)), col, -1)
            else:
                cv2.fillPoly(bgr, [pts], col)
                cv2.polylines(bgr, [pts], True, (255, 255, 255), 1)
    if path_xy_m is not None and len(path_xy_m) > 1:
        pts = np.round(px(np.asarray(path_xy_m)[:, :2])).astype(np.int32)
        cv2.polylines(bgr, [pts], False, (0, 0, 255), max(1, int(0.4 / res)))
    if task is not None:
        c = tuple(int(v) for v in np.round(px(task.position_world_m[:2])))
        cv2.circle(bgr, c, int(4.0 / res), (0, 0, 255), max(2, int(0.6 / res)))
        cv2.putText(
            bgr,
            task.instance_name,
            (c[0] + int(5 / res), c[1]),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.8,
            (0, 0, 255),
            2,
        )
    if pixel_m is not None and pixel_m > res:
        f = res / pixel_m
        bgr = cv2.resize(bgr, None, fx=f, fy=f, interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(bgr[..., ::-1])


def _top_below_roof(w, roof_id: int) -> tuple[np.ndarray, np.ndarray]:
    """Class and top of the highest non-roof interval under a roof slab (else -1, 0)."""
    nx, ny = w.shape
    cls = np.full(nx * ny, -1, np.int32)
    top = np.zeros(nx * ny, np.float32)
    if roof_id < 0 or w.iv_lo_m.size == 0:
        return cls.reshape(nx, ny), top.reshape(nx, ny)
    cell = np.repeat(np.arange(nx * ny), np.diff(w.cell_start))
    is_roof = w.iv_class == roof_id
    roofed = np.zeros(nx * ny, bool)
    roofed[cell[is_roof]] = True
    keep = (~is_roof) & roofed[cell]
    # the last kept interval per cell is the highest (intervals sorted by lo)
    cls[cell[keep]] = w.iv_class[keep]
    top[cell[keep]] = w.iv_hi_m[keep]
    roof_only = roofed & (cls < 0)
    cls[roof_only] = w.ground_class.ravel()[roof_only]
    return cls.reshape(nx, ny), top.reshape(nx, ny)


def save_png(path: str | Path, rgb: np.ndarray) -> Path:
    ok, buf = cv2.imencode(
        ".png", np.ascontiguousarray(rgb[..., ::-1]), [cv2.IMWRITE_PNG_COMPRESSION, 9]
    )
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return atomic_write_bytes(path, buf.tobytes())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="campus", help="configs/scene/<name>.yaml")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--task-seed", type=int, default=0, help="draws the target from the prior")
    ap.add_argument("--time", type=float, default=0.0, help="agents' time, s")
    ap.add_argument("--pixel", type=float, default=0.4, help="metres per output pixel")
    ap.add_argument(
        "--panorama",
        action="store_true",
        help="render the camera's panorama from a random free start instead",
    )
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)
    from get_jax.sim.scene import generate
    from get_jax.sim.scene_spec import load_scene_spec

    scene = generate(load_scene_spec(args.scene), args.seed)
    task = scene.sample_task(args.task_seed)
    if args.panorama:
        from get_jax.sim.episode import make_episode

        ep = make_episode(scene)
        ep.reset(args.task_seed, task=task)
        img = ep.last_frame.rgb
    else:
        img = top_down(scene, args.time, task=task, pixel_m=args.pixel)
    p = save_png(args.out, img)
    print(f"wrote {p} ({p.stat().st_size // 1024} KB), target {task.instance_name}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
