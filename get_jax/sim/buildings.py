"""Scene 2: four semi-open buildings A-D joined by covered walkways (paper: 200 m x 100 m).

Each building has a corridor along its long axis, open at both ends (semi-open), classrooms on
both sides with a door onto the corridor and a door sign beside it that can be read only near
the door, a roof slab over everything, and a large building sign (its own class,
``sign_building_X``) on the roof edge facing the courtyard and at both corridor ends, visible
from afar. A cross corridor leads from the middle of the corridor to the courtyard side.
Covered walkways (roof on pillars) join A-B and D-C end to end and A-D, B-C across the courtyard.
Buildings A, B are in the north row, D, C in the south row.

Targets: classrooms, named ``"<building>-<number>"`` (``A-101``, ``A-102``, ...: odd numbers on
the north side of a corridor, even on the south side). The classroom instance's position is a
point in the corridor 0.8 m in front of its door; its size is the room width. The task prior
``target_prior`` weighs buildings (tags ``A``..``D``); rooms within one are uniform.
"""

from __future__ import annotations

import numpy as np

from get_jax.sim.agents import KIND_PEDESTRIAN, make_agents
from get_jax.sim.scene_spec import SceneSpec
from get_jax.sim.worlds import WorldBuilder

LETTERS = "ABCD"


def generate_buildings(spec: SceneSpec, seed: int):
    from get_jax.sim.scene import Scene

    if spec.n_buildings != 4:
        raise ValueError(
            f"the buildings scene has exactly 4 buildings (A-D), got {spec.n_buildings}"
        )
    sx, sy = spec.size_x_m, spec.size_y_m
    depth = spec.building_depth_m
    if sy < 2 * depth + 12 or sx < 120:
        raise ValueError(
            f"buildings scene of {sx} x {sy} m is too small for two rows of "
            f"{depth} m deep buildings"
        )
    rng = np.random.default_rng([seed, 2])
    b = WorldBuilder(
        spec.scene,
        seed,
        spec.class_names,
        (sx, sy),
        spec.resolution_m,
        max_layers=4,
        block_cells=spec.block_cells,
        default_ground="ground",
    )
    wh, wt = spec.wall_height_m, 0.4
    roof_lo, roof_hi = wh, wh + 0.3
    cw, dw = spec.corridor_width_m, spec.door_width_m
    gap = rng.uniform(16.0, 24.0)  # courtyard between the rows
    length = (sx - gap - 20.0) / 2
    y_s0 = (sy - 2 * depth - gap) / 2  # south row bottom
    rows = {
        "A": (10.0, y_s0 + depth + gap),
        "B": (10.0 + length + gap, y_s0 + depth + gap),
        "D": (10.0, y_s0),
        "C": (10.0 + length + gap, y_s0),
    }
    # lawns and trees around
    b.ground_rect(0, 0, sx, y_s0 - 3, "lawn")
    b.ground_rect(0, y_s0 + 2 * depth + gap + 3, sx, sy, "lawn")
    targets = []
    corridor_lanes = []
    meta_buildings = {}
    for letter in LETTERS:
        x0, y0 = rows[letter]
        x0 += rng.uniform(-2.0, 2.0)
        bl = length + rng.uniform(-4.0, 0.0)
        x1, y1 = x0 + bl, y0 + depth
        north_row = letter in "AB"
        cy = (y0 + y1) / 2 + rng.uniform(-1.0, 1.0)
        c0, c1 = cy - cw / 2, cy + cw / 2
        bid = b.add_instance(
            f"building-{letter}",
            f"sign_building_{letter}",
            ((x0 + x1) / 2, (y0 + y1) / 2, roof_hi),
            bl,
        )
        b.ground_rect(x0, y0, x1, y1, "floor")
        b.ground_rect(x0, c0, x1, c1, "corridor")
        # exterior walls (ends open at the corridor)
        b.solid_rect(x0, y0, x1, y0 + wt, 0, wh, "wall", bid)
        b.solid_rect(x0, y1 - wt, x1, y1, 0, wh, "wall", bid)
        for xe in (x0, x1 - wt):
            b.solid_rect(xe, y0 + wt, xe + wt, c0, 0, wh, "wall", bid)
            b.solid_rect(xe, c1, xe + wt, y1 - wt, 0, wh, "wall", bid)
        # cross corridor toward the courtyard, from the corridor middle
        xm = (x0 + x1) / 2 + rng.uniform(-5.0, 5.0)
        xc0, xc1 = xm - cw / 2, xm + cw / 2
        if north_row:
            b.ground_rect(xc0, y0, xc1, c0, "corridor")
            b.clear_rect(xc0, y0, xc1, y0 + wt)
        else:
            b.ground_rect(xc0, c1, xc1, y1, "corridor")
            b.clear_rect(xc0, y1 - wt, xc1, y1)
        # rooms on both sides of the corridor
        numbers = {"north": 101, "south": 102}
        for side in ("north", "south"):
            ry0, ry1 = (c1 + wt, y1 - wt) if side == "north" else (y0 + wt, c0 - wt)
            wall_y0, wall_y1 = (c1, c1 + wt) if side == "north" else (c0 - wt, c0)
            b.solid_rect(x0 + wt, wall_y0, x1 - wt, wall_y1, 0, wh, "wall", bid)
            xs = x0 + wt
            cross_side = "south" if north_row else "north"
            cross_done = side != cross_side
            while True:
                rw = rng.uniform(*spec.room_width_range_m)
                if xs + rw > x1 - wt - 0.5:
                    break
                xe = xs + rw
                if not cross_done and xe > xc0 - 0.5:
                    # this slot holds the cross corridor: walls on both sides of it
                    b.clear_rect(xc0, wall_y0, xc1, wall_y1)
                    b.solid_rect(xc0 - wt, ry0, xc0, ry1, 0, wh, "wall", bid)
                    b.solid_rect(xc1, ry0, xc1 + wt, ry1, 0, wh, "wall", bid)
                    xs = xc1 + wt
                    cross_done = True
                    continue
                # partition wall at the room's east end
                b.solid_rect(xe - wt, ry0, xe, ry1, 0, wh, "wall", bid)
                number = numbers[side]
                numbers[side] += 2
                name = f"{letter}-{number}"
                dx0 = xs + 1.0
                dx1 = dx0 + dw
                front_y = c1 - 0.8 if side == "north" else c0 + 0.8
                rid = b.add_instance(name, "door", ((dx0 + dx1) / 2, front_y, 1.0), rw)
                b.clear_rect(dx0, wall_y0, dx1, wall_y1)
                b.solid_rect(dx0, wall_y0, dx1, wall_y1, 0, 2.1, "door", rid)
                b.solid_rect(dx0, wall_y0, dx1, wall_y1, 2.1, wh, "wall", bid)
                # door sign on the wall beside the door, eye height
                sx0, sx1 = dx1, dx1 + 0.6
                b.clear_rect(sx0, wall_y0, sx1, wall_y1)
                b.solid_rect(sx0, wall_y0, sx1, wall_y1, 0, 1.4, "wall", bid)
                b.solid_rect(sx0, wall_y0, sx1, wall_y1, 1.4, 1.9, "door_sign", rid)
                b.solid_rect(sx0, wall_y0, sx1, wall_y1, 1.9, wh, "wall", bid)
                targets.append((rid, letter))
                xs = xe
        # roof over the whole building
        b.solid_rect(x0, y0, x1, y1, roof_lo, roof_hi, "roof", bid)
        # building signs above the roof edge: courtyard side and both corridor ends
        sign_cls = f"sign_building_{letter}"
        ys = (y0, y0 + wt) if north_row else (y1 - wt, y1)
        b.solid_rect(xm - 4.0, ys[0], xm + 4.0, ys[1], roof_hi, roof_hi + 1.8, sign_cls, bid)
        for xe in (x0, x1 - wt):
            b.solid_rect(xe, c1 + 0.5, xe + wt, c1 + 4.5, roof_hi, roof_hi + 1.5, sign_cls, bid)
        corridor_lanes.append((x0 + 1.0, cy - 0.6, x1 - 1.0, cy - 0.6))
        meta_buildings[letter] = dict(
            rect=(x0, y0, x1, y1), corridor_y=(c0, c1), cross_x=(xc0, xc1)
        )
    # covered walkways: roof slab on pillars
    ww = spec.walkway_width_m

    def walkway(x0, y0, x1, y1, along_x):
        b.ground_rect(x0, y0, x1, y1, "walkway")
        b.solid_rect(x0, y0, x1, y1, wh - 0.2, wh + 0.1, "roof", -1)
        n = max(2, int((x1 - x0 if along_x else y1 - y0) // 6.0))
        for k in range(n + 1):
            f = k / n
            if along_x:
                px = x0 + 0.3 + f * (x1 - x0 - 0.6)
                for py in (y0 + 0.2, y1 - 0.2):
                    b.solid_rect(px - 0.2, py - 0.2, px + 0.2, py + 0.2, 0, wh - 0.2, "pillar")
            else:
                py = y0 + 0.3 + f * (y1 - y0 - 0.6)
                for px in (x0 + 0.2, x1 - 0.2):
                    b.solid_rect(px - 0.2, py - 0.2, px + 0.2, py + 0.2, 0, wh - 0.2, "pillar")

    mb = meta_buildings
    for left, right in (("A", "B"), ("D", "C")):
        ax1 = mb[left]["rect"][2]
        bx0 = mb[right]["rect"][0]
        cyl = 0.5 * (sum(mb[left]["corridor_y"]) + sum(mb[right]["corridor_y"])) / 2
        walkway(ax1, cyl - ww / 2, bx0, cyl + ww / 2, True)
        # connect corridor ends of slightly different y through the walkway floor
        for lt in (left, right):
            c0, c1 = mb[lt]["corridor_y"]
            xe = mb[lt]["rect"][2] if lt == left else mb[lt]["rect"][0]
            b.ground_rect(
                min(xe, xe + (2 if lt == left else -2)),
                min(c0, cyl - ww / 2),
                max(xe, xe + (2 if lt == left else -2)),
                max(c1, cyl + ww / 2),
                "walkway",
            )
    for top, bot in (("A", "D"), ("B", "C")):
        xa = 0.5 * (sum(mb[top]["cross_x"]) + sum(mb[bot]["cross_x"])) / 2
        yb1 = mb[bot]["rect"][3]
        ya0 = mb[top]["rect"][1]
        walkway(xa - ww / 2, yb1, xa + ww / 2, ya0, False)
        for lt in (top, bot):
            xc0, xc1 = mb[lt]["cross_x"]
            yb = mb[lt]["rect"][1] if lt == top else mb[lt]["rect"][3]
            b.ground_rect(
                min(xc0, xa - ww / 2),
                min(yb, yb + (-2 if lt == top else 2)),
                max(xc1, xa + ww / 2),
                max(yb, yb + (-2 if lt == top else 2)),
                "walkway",
            )
    # trees on the lawns
    n_tree = 0
    pts: list[tuple[float, float]] = []
    # tree centres: on the lawns, canopies (2 m) clear of the paved ring around the buildings
    lawn_rects = [(3, 2.5, sx - 3, y_s0 - 5.5), (3, y_s0 + 2 * depth + gap + 5.5, sx - 3, sy - 2.5)]
    lawn_rects = [r for r in lawn_rects if r[2] > r[0] and r[3] > r[1]]
    for _ in range(spec.n_trees * 20):
        if n_tree >= spec.n_trees or not lawn_rects:
            break
        x0, y0, x1, y1 = lawn_rects[rng.integers(len(lawn_rects))]
        tx, ty = rng.uniform(x0, x1), rng.uniform(y0, y1)
        if any((tx - px) ** 2 + (ty - py) ** 2 < 36.0 for px, py in pts):
            continue
        pts.append((tx, ty))
        b.tree(f"tree-{n_tree}", tx, ty, rng)
        n_tree += 1
    first = len(b.instances)
    ped = make_agents(
        rng,
        KIND_PEDESTRIAN,
        np.array(corridor_lanes),
        spec.n_pedestrians,
        spec.pedestrian_speed_range_mps,
        (spec.pedestrian_radius_m, spec.pedestrian_radius_m),
        spec.pedestrian_height_m,
        b.cid("pedestrian"),
        first,
        None,
    )
    for k in range(ped.n):
        b.add_instance(f"pedestrian-{k}", "pedestrian", (0, 0, 0.85), 0.6)
    world = b.build()
    world.meta.update(buildings=meta_buildings, lanes_pedestrian=np.array(corridor_lanes))
    return Scene(
        spec=spec,
        world=world,
        agents=ped,
        target_candidates=tuple(targets),
        robot_ground_classes=("ground", "lawn", "corridor", "walkway", "floor"),
    )
