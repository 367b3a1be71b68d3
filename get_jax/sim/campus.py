"""Scene 1: a procedural outdoor campus (paper: 320 m x 210 m, find a target vehicle).

Layout, all from one seed: a grid of roads with irregular spacing (perimeter roads included),
each road two lanes plus 2 m roadside parking strips; every block has a sidewalk ring and is cut
into lots, each a building (rectangular or L-shaped footprint, varied height, roof slab), a
parking area (rows of stalls, a share of them taken by parked vehicles) or a lawn with trees
(trunk + canopy: a semi-open structure the robot passes under). Vehicles drive clockwise lane
loops around blocks (right-hand traffic); pedestrians walk sidewalk loops.

Targets: parked vehicles, tagged ``"parking"`` or ``"roadside"``; the task prior
(``target_prior``) draws the tag first, then a vehicle uniformly.
"""

from __future__ import annotations

import numpy as np

from get_jax.sim.agents import KIND_PEDESTRIAN, KIND_VEHICLE, concat, make_agents
from get_jax.sim.scene_spec import SceneSpec
from get_jax.sim.worlds import WorldBuilder


def _road_positions(rng: np.random.Generator, extent: float, half_w: float, lo: float, hi: float):
    """Road centre lines from ``half_w`` to ``extent - half_w`` with spacing drawn in [lo, hi]."""
    span = extent - 2 * half_w
    n = max(1, int(round(span / (0.5 * (lo + hi)))))
    sizes = rng.uniform(lo, hi, n)
    sizes *= span / sizes.sum()
    return half_w + np.concatenate([[0.0], np.cumsum(sizes)])


def generate_campus(spec: SceneSpec, seed: int):
    from get_jax.sim.scene import Scene

    rng = np.random.default_rng([seed, 1])
    b = WorldBuilder(
        spec.scene,
        seed,
        spec.class_names,
        (spec.size_x_m, spec.size_y_m),
        spec.resolution_m,
        max_layers=3,
        block_cells=spec.block_cells,
        default_ground="lawn",
    )
    rw, sw = spec.road_width_m, spec.sidewalk_width_m
    lo, hi = spec.block_size_range_m
    if min(spec.size_x_m, spec.size_y_m) < lo + rw:
        raise ValueError(
            f"campus of {spec.size_x_m} x {spec.size_y_m} m is too small for blocks of {lo} m"
        )
    xr = _road_positions(rng, spec.size_x_m, rw / 2, lo, hi)
    yr = _road_positions(rng, spec.size_y_m, rw / 2, lo, hi)
    # roads
    for x in xr:
        b.ground_rect(x - rw / 2, 0, x + rw / 2, spec.size_y_m, "road")
    for y in yr:
        b.ground_rect(0, y - rw / 2, spec.size_x_m, y + rw / 2, "road")
    blocks = []
    for i in range(len(xr) - 1):
        for j in range(len(yr) - 1):
            blocks.append((xr[i] + rw / 2, yr[j] + rw / 2, xr[i + 1] - rw / 2, yr[j + 1] - rw / 2))
    vlen, vwid, vhgt = spec.vehicle_size_m
    vehicles = []  # (name, tag, x, y)
    n_building = 0
    lots = []
    for bx0, by0, bx1, by1 in blocks:
        b.ground_rect(bx0, by0, bx1, by1, "sidewalk")
        lx0, ly0, lx1, ly1 = bx0 + sw, by0 + sw, bx1 - sw, by1 - sw
        b.ground_rect(lx0, ly0, lx1, ly1, "lawn")
        # split the lot into 1-3 parts along its longer side
        along_x = (lx1 - lx0) >= (ly1 - ly0)
        length = (lx1 - lx0) if along_x else (ly1 - ly0)
        n_parts = int(np.clip(length // 35, 1, 3))
        cuts = np.sort(rng.uniform(0.3, 0.7, n_parts - 1)) if n_parts > 1 else np.zeros(0)
        edges = np.concatenate([[0.0], cuts * length, [length]])
        for k in range(n_parts):
            if along_x:
                lots.append((lx0 + edges[k], ly0, lx0 + edges[k + 1], ly1))
            else:
                lots.append((lx0, ly0 + edges[k], lx1, ly0 + edges[k + 1]))
    order = rng.permutation(len(lots))
    n_park = max(1, int(round(spec.parking_fraction * len(lots))))
    n_lawn = int(round(spec.lawn_fraction * len(lots)))
    kinds = {}
    for rank, li in enumerate(order):
        kinds[li] = "parking" if rank < n_park else "lawn" if rank < n_park + n_lawn else "building"
    lawns = []
    for li, (x0, y0, x1, y1) in enumerate(lots):
        kind = kinds[li]
        if kind == "building":
            m = rng.uniform(3.0, 7.0)
            fx0, fy0, fx1, fy1 = x0 + m, y0 + m, x1 - m, y1 - m
            if fx1 - fx0 < 6 or fy1 - fy0 < 6:
                lawns.append((x0, y0, x1, y1))
                continue
            h = rng.uniform(*spec.building_height_range_m)
            iid = b.add_instance(
                f"building-{n_building}",
                "building",
                ((fx0 + fx1) / 2, (fy0 + fy1) / 2, h / 2),
                max(fx1 - fx0, fy1 - fy0),
            )
            n_building += 1
            rects = [(fx0, fy0, fx1, fy1)]
            if rng.random() < 0.4:  # L shape: cut one corner away
                cx = fx0 + (fx1 - fx0) * rng.uniform(0.4, 0.6)
                cy = fy0 + (fy1 - fy0) * rng.uniform(0.4, 0.6)
                rects = [(fx0, fy0, cx, fy1), (cx, fy0, fx1, cy)]
                if rng.random() < 0.5:
                    rects = [(fx0, fy0, fx1, cy), (fx0, cy, cx, fy1)]
            for r in rects:
                b.solid_rect(*r, 0.0, h - 0.3, "building", iid)
                b.solid_rect(*r, h - 0.3, h, "roof", iid)
        elif kind == "parking":
            pid = b.add_instance(
                f"parking-{li}", "parking", ((x0 + x1) / 2, (y0 + y1) / 2, 0), max(x1 - x0, y1 - y0)
            )
            b.ground_rect(x0 + 1, y0 + 1, x1 - 1, y1 - 1, "parking", pid)
            # rows of stalls along x: stall 2.6 m wide, 5.4 m deep, double rows and 6.5 m aisles
            y = y0 + 2.0
            while y + 2 * 5.4 <= y1 - 2.0:
                for row_y in (y, y + 5.4):
                    x = x0 + 2.0
                    while x + 2.6 <= x1 - 2.0:
                        if rng.random() < spec.parking_occupancy:
                            vehicles.append(("parking", x + 1.3, row_y + 2.7, np.pi / 2))
                        x += 2.6
                y += 2 * 5.4 + 6.5
        else:
            lawns.append((x0, y0, x1, y1))
    # roadside vehicles in the 2 m strips, away from intersections
    strips = []
    for x in xr:
        for side in (-1, 1):
            strips.append(("x", x + side * (rw / 2 - 1.0)))
    for y in yr:
        for side in (-1, 1):
            strips.append(("y", y + side * (rw / 2 - 1.0)))
    placed = 0
    tries = 0
    while placed < spec.n_roadside_vehicles and tries < 50 * (spec.n_roadside_vehicles + 1):
        tries += 1
        axis, c = strips[rng.integers(len(strips))]
        if axis == "x":
            if not (vwid / 2 < c < spec.size_x_m - vwid / 2):
                continue
            t = rng.uniform(0, spec.size_y_m)
            if np.min(np.abs(yr - t)) < rw / 2 + vlen + 3.0:
                continue
            cand = ("roadside", c, t, np.pi / 2)
        else:
            if not (vwid / 2 < c < spec.size_y_m - vwid / 2):
                continue
            t = rng.uniform(0, spec.size_x_m)
            if np.min(np.abs(xr - t)) < rw / 2 + vlen + 3.0:
                continue
            cand = ("roadside", t, c, 0.0)
        if any(
            v[0] == "roadside" and np.hypot(v[1] - cand[1], v[2] - cand[2]) < vlen + 1.0
            for v in vehicles
        ):
            continue
        vehicles.append(cand)
        placed += 1
    vehicle_tags = []
    for k, (tag, x, y, yaw) in enumerate(vehicles):
        iid = b.add_instance(f"vehicle-{k}", "vehicle", (x, y, vhgt / 2), vlen)
        vehicle_tags.append(tag)
        hx, hy = (vlen / 2, vwid / 2) if abs(np.cos(yaw)) > 0.5 else (vwid / 2, vlen / 2)
        b.solid_rect(x - hx, y - hy, x + hx, y + hy, 0.0, vhgt, "vehicle", iid)
    # trees on lawns (spacing >= 6 m), trunk + canopy
    n_tree = 0
    if lawns:
        areas = np.array([(x1 - x0) * (y1 - y0) for x0, y0, x1, y1 in lawns])
        pts: list[tuple[float, float]] = []
        for _ in range(spec.n_trees * 20):
            if n_tree >= spec.n_trees:
                break
            x0, y0, x1, y1 = lawns[rng.choice(len(lawns), p=areas / areas.sum())]
            if x1 - x0 < 6 or y1 - y0 < 6:
                continue
            tx, ty = rng.uniform(x0 + 3, x1 - 3), rng.uniform(y0 + 3, y1 - 3)
            if any((tx - px) ** 2 + (ty - py) ** 2 < 36.0 for px, py in pts):
                continue
            pts.append((tx, ty))
            b.tree(f"tree-{n_tree}", tx, ty, rng)
            n_tree += 1
    # moving agents
    first = len(b.instances)
    lanes_v = np.array(
        [(x0 - 3.5, y0 - 3.5, x1 + 3.5, y1 + 3.5) for x0, y0, x1, y1 in blocks], np.float64
    )
    lanes_p = np.array(
        [(x0 + sw / 2, y0 + sw / 2, x1 - sw / 2, y1 - sw / 2) for x0, y0, x1, y1 in blocks]
    )
    ped = make_agents(
        rng,
        KIND_PEDESTRIAN,
        lanes_p,
        spec.n_pedestrians,
        spec.pedestrian_speed_range_mps,
        (spec.pedestrian_radius_m, spec.pedestrian_radius_m),
        spec.pedestrian_height_m,
        b.cid("pedestrian"),
        first,
        None,
    )
    veh = make_agents(
        rng,
        KIND_VEHICLE,
        lanes_v,
        spec.n_moving_vehicles,
        spec.vehicle_speed_range_mps,
        (vlen / 2, vwid / 2),
        vhgt,
        b.cid("vehicle"),
        first + ped.n,
        True,
    )
    for k in range(ped.n):
        b.add_instance(f"pedestrian-{k}", "pedestrian", (0, 0, 0.85), 0.6)
    for k in range(veh.n):
        b.add_instance(f"car-{k}", "vehicle", (0, 0, vhgt / 2), vlen)
    world = b.build()
    targets = [
        (world.instances[i].instance_id, tag)
        for i, tag in zip(
            [inst.instance_id for inst in world.instances if inst.name.startswith("vehicle-")],
            vehicle_tags,
            strict=True,
        )
    ]
    world.meta.update(
        roads_x_m=xr, roads_y_m=yr, blocks=blocks, lanes_vehicle=lanes_v, lanes_pedestrian=lanes_p
    )
    return Scene(
        spec=spec,
        world=world,
        agents=concat([ped, veh]),
        target_candidates=tuple(targets),
        robot_ground_classes=("road", "sidewalk", "lawn", "parking", "ground"),
    )
