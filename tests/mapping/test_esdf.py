"""ESDF window: exactness against scipy, interpolation, gradients, rebuild policy, bad input."""

from __future__ import annotations

from pathlib import Path

import hydra
import jax
import jax.numpy as jnp
import numpy as np
import pytest
import scipy.ndimage as ndi
from hypothesis import given, settings
from hypothesis import strategies as st

from get_jax.mapping import esdf
from get_jax.mapping.grid2d import FREE, OCCUPIED, UNKNOWN, Grid2D
from get_jax.testing import TraceCounter

ROOT = Path(__file__).resolve().parents[2]
RES = 0.1


def scipy_signed(obstacle: np.ndarray, res: float) -> np.ndarray:
    return res * (ndi.distance_transform_edt(~obstacle) - ndi.distance_transform_edt(obstacle))


def blocky(shape: tuple[int, ...], frac: float, rng: np.random.Generator) -> np.ndarray:
    m = np.zeros(shape, bool)
    while m.mean() < frac:
        lo = [rng.integers(0, s) for s in shape]
        ext = [rng.integers(1, max(2, s // 5)) for s in shape]
        m[tuple(slice(a, a + e) for a, e in zip(lo, ext, strict=True))] = True
    return m


def build_mask(spec, obstacle, origin=None, params=None):
    params = params or esdf.EsdfParams()
    origin = np.zeros(spec.ndim, np.float32) if origin is None else origin
    return esdf.build_esdf_from_mask_jit(
        spec, params, jnp.asarray(obstacle), jnp.asarray(origin, jnp.float32), jnp.zeros(2)
    )


@pytest.mark.parametrize("kind", ["random", "blocky"])
@pytest.mark.parametrize("shape", [(37, 53), (64, 48)])
def test_matches_scipy_2d(kind: str, shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(sum(shape) + len(kind))
    obstacle = rng.random(shape) < 0.2 if kind == "random" else blocky(shape, 0.1, rng)
    spec = esdf.EsdfSpec(size_cells=shape, resolution_m=RES)
    w = build_mask(spec, obstacle)
    np.testing.assert_allclose(np.asarray(w.distance_m), scipy_signed(obstacle, RES), atol=1e-4)
    assert bool(w.valid)


def test_matches_scipy_3d() -> None:
    rng = np.random.default_rng(3)
    shape = (24, 20, 8)
    spec = esdf.EsdfSpec(size_cells=shape, resolution_m=0.2)
    sparse = np.zeros(shape, bool)
    sparse[3, 17, 2] = sparse[20, 1, 7] = True
    for obstacle in (blocky(shape, 0.1, rng), sparse):
        w = build_mask(spec, obstacle)
        ref = scipy_signed(obstacle, 0.2)
        np.testing.assert_allclose(np.asarray(w.distance_m), ref, atol=1e-4)


@settings(deadline=None, max_examples=15)
@given(
    seed=st.integers(0, 2**31 - 1),
    frac=st.floats(0.001, 0.9),
)
def test_matches_scipy_property(seed: int, frac: float) -> None:
    rng = np.random.default_rng(seed)
    shape = (40, 30)
    obstacle = rng.random(shape) < frac
    obstacle[0, 0] = True  # at least one obstacle and (frac < 1) almost surely one free cell
    obstacle[-1, -1] = False
    spec = esdf.EsdfSpec(size_cells=shape, resolution_m=RES)
    w = build_mask(spec, obstacle)
    np.testing.assert_allclose(np.asarray(w.distance_m), scipy_signed(obstacle, RES), atol=1e-4)


@pytest.mark.parametrize("n_columns", [1, 16, 17])
def test_nearly_empty_windows(n_columns: int) -> None:
    """Few obstacle columns take the brute-force branch (<= 16), more the early-stop loop."""
    shape = (50, 70)
    rng = np.random.default_rng(n_columns)
    obstacle = np.zeros(shape, bool)
    cols = rng.choice(shape[1], n_columns, replace=False)
    rows = rng.choice(shape[0], n_columns, replace=False)
    obstacle[rows, cols] = True  # n distinct rows and columns: n sites along either axis
    spec = esdf.EsdfSpec(size_cells=shape, resolution_m=RES)
    w = build_mask(spec, obstacle)
    np.testing.assert_allclose(np.asarray(w.distance_m), scipy_signed(obstacle, RES), atol=1e-4)


def test_all_free_and_all_occupied_are_defined() -> None:
    spec = esdf.EsdfSpec(size_cells=(30, 40), resolution_m=RES)
    free = build_mask(spec, np.zeros((30, 40), bool))
    occ = build_mask(spec, np.ones((30, 40), bool))
    assert np.allclose(np.asarray(free.distance_m), spec.diagonal_m)
    assert np.allclose(np.asarray(occ.distance_m), -spec.diagonal_m)
    assert np.isclose(spec.diagonal_m, RES * np.hypot(29, 39))


def test_truncation_clips_exactly() -> None:
    rng = np.random.default_rng(5)
    obstacle = blocky((60, 60), 0.05, rng)
    spec = esdf.EsdfSpec(size_cells=(60, 60), resolution_m=RES)
    params = esdf.EsdfParams(max_distance_m=0.7)
    w = build_mask(spec, obstacle, params=params)
    ref = np.clip(scipy_signed(obstacle, RES), -0.7, 0.7)
    np.testing.assert_allclose(np.asarray(w.distance_m), ref, atol=1e-4)


def read_real_slice(path: Path) -> tuple[np.ndarray, np.ndarray, float]:
    """Occupied leaves of the real octree in a 0.2-1.2 m band, rasterised to its resolution."""
    pyoctomap = pytest.importorskip("pyoctomap")
    tree = pyoctomap.OcTree(0.1)
    assert tree.readBinary(str(path))
    res = tree.getResolution()
    lo = np.array([-8.0, -7.5])
    shape = (int(39.0 / res) + 1, int(15.0 / res) + 1)
    obstacle = np.zeros(shape, bool)
    for leaf in tree.begin_leafs():
        if not tree.isNodeOccupied(leaf.current_node):
            continue
        x, y, z = leaf.getCoordinate()
        half = leaf.getSize() / 2
        if z + half < 0.2 or z - half > 1.2:
            continue
        i0 = np.floor((np.array([x, y]) - half - lo) / res + 1e-6).astype(int)
        n = max(1, int(round(leaf.getSize() / res)))
        obstacle[max(i0[0], 0) : i0[0] + n, max(i0[1], 0) : i0[1] + n] = True
    return obstacle, lo, res


def test_matches_scipy_on_real_map_slice(shared_data: Path) -> None:
    obstacle, lo, res = read_real_slice(shared_data / "octomap_geb079.bt")
    assert 0.005 < obstacle.mean() < 0.5
    values = np.where(obstacle, OCCUPIED, FREE).astype(np.int8)
    grid = Grid2D(
        values=jnp.asarray(values), origin_xy_m=jnp.asarray(lo, jnp.float32), resolution_m=res
    )
    spec = esdf.EsdfSpec(size_cells=(256, 160), resolution_m=res)
    center = jnp.array([5.0, 0.0], jnp.float32)
    w = esdf.build_esdf_jit(spec, esdf.EsdfParams(), grid, center)
    start = np.asarray(esdf.window_origin_cells(spec, grid, center))
    assert np.all(start >= 0) and np.all(start + np.array(spec.size_cells) <= obstacle.shape)
    cut = obstacle[start[0] : start[0] + 256, start[1] : start[1] + 160]
    assert cut.any() and not cut.all()
    np.testing.assert_allclose(np.asarray(w.distance_m), scipy_signed(cut, res), atol=1e-4)
    np.testing.assert_allclose(np.asarray(w.origin_xy_m), lo + start * res, atol=1e-5)


def test_window_cut_from_grid_and_unknown_mode() -> None:
    rng = np.random.default_rng(11)
    values = rng.choice([UNKNOWN, FREE, OCCUPIED], size=(80, 70), p=[0.1, 0.8, 0.1])
    values = values.astype(np.int8)
    grid = Grid2D(values=jnp.asarray(values), origin_xy_m=jnp.array([-3.0, 2.0]), resolution_m=RES)
    center = jnp.array([-2.0, 3.0])  # near the grid corner: part of the window is off the grid
    for unknown_is_obstacle in (True, False):
        spec = esdf.EsdfSpec(
            size_cells=(40, 30), resolution_m=RES, unknown_is_obstacle=unknown_is_obstacle
        )
        w = esdf.build_esdf_jit(spec, esdf.EsdfParams(), grid, center)
        start = np.asarray(esdf.window_origin_cells(spec, grid, center))
        np.testing.assert_array_equal(start, [10 - 20, 10 - 15])
        padded = np.full((120, 100), UNKNOWN, np.int8)
        padded[20:100, 15:85] = values
        cut = padded[20 + start[0] : 20 + start[0] + 40, 15 + start[1] : 15 + start[1] + 30]
        obstacle = (cut == OCCUPIED) | (unknown_is_obstacle & (cut == UNKNOWN))
        np.testing.assert_allclose(np.asarray(w.distance_m), scipy_signed(obstacle, RES), atol=1e-4)
        np.testing.assert_allclose(np.asarray(w.center_xy_m), center)


def test_interpolation_exact_at_centres_and_linear_fields() -> None:
    spec = esdf.EsdfSpec(size_cells=(20, 16), resolution_m=0.5)
    obstacle = np.zeros((20, 16), bool)
    obstacle[:, 0] = True  # distance grows linearly in y: d = 0.5 * iy
    origin = np.array([1.0, -2.0], np.float32)
    w = build_mask(spec, obstacle, origin=origin)
    ix, iy = np.meshgrid(np.arange(20), np.arange(16), indexing="ij")
    centres = origin + (np.stack([ix, iy], -1).reshape(-1, 2) + 0.5) * 0.5
    d = esdf.esdf_distance_jit(spec, w, jnp.asarray(centres))
    np.testing.assert_allclose(np.asarray(d), np.asarray(w.distance_m).reshape(-1), atol=1e-5)
    pts = jnp.array([[3.3, -1.2], [5.05, 2.6]])
    d, g = esdf.esdf_distance_and_gradient_jit(spec, w, pts)
    expect = (np.asarray(pts)[:, 1] - (-2.0)) - 0.25  # 0.5 * (u - 0.5), u = (y - oy) / 0.5
    np.testing.assert_allclose(np.asarray(d), expect, atol=1e-5)
    np.testing.assert_allclose(np.asarray(g), [[0.0, 1.0], [0.0, 1.0]], atol=1e-5)


def test_gradient_matches_finite_differences_and_jax_grad() -> None:
    rng = np.random.default_rng(2)
    obstacle = blocky((40, 40), 0.1, rng)
    spec = esdf.EsdfSpec(size_cells=(40, 40), resolution_m=RES)
    w = build_mask(spec, obstacle)
    # points at cell-interior offsets (away from the cell-centre lattice kinks)
    cells = rng.integers(1, 38, size=(50, 2))
    pts = (cells + 0.5 + rng.uniform(0.2, 0.8, size=(50, 2))) * RES
    pts = jnp.asarray(pts, jnp.float32)
    _, g = esdf.esdf_distance_and_gradient_jit(spec, w, pts)
    h = 1e-3
    with jax.enable_x64(False):
        fd = []
        for a in range(2):
            e = np.zeros(2, np.float32)
            e[a] = h
            dp = esdf.esdf_distance_jit(spec, w, pts + e)
            dm = esdf.esdf_distance_jit(spec, w, pts - e)
            fd.append((np.asarray(dp) - np.asarray(dm)) / (2 * h))
    np.testing.assert_allclose(np.asarray(g), np.stack(fd, -1), atol=2e-2)
    total = jax.grad(lambda p: jnp.sum(esdf.esdf_distance(spec, w, p)))(pts)
    np.testing.assert_allclose(np.asarray(total), np.asarray(g), atol=1e-6)


def test_trilinear_3d_gradient() -> None:
    spec = esdf.EsdfSpec(size_cells=(10, 12, 8), resolution_m=0.25)
    obstacle = np.zeros(spec.size_cells, bool)
    obstacle[:, :, 0] = True  # floor: d = 0.25 * iz
    w = build_mask(spec, obstacle, origin=np.array([0.0, 0.0, -1.0], np.float32))
    pts = jnp.array([[1.1, 1.3, -0.4], [2.0, 0.7, 0.3]])
    d, g = esdf.esdf_distance_and_gradient_jit(spec, w, pts)
    np.testing.assert_allclose(np.asarray(d), np.asarray(pts)[:, 2] + 1.0 - 0.125, atol=1e-5)
    np.testing.assert_allclose(np.asarray(g), [[0, 0, 1], [0, 0, 1]], atol=1e-5)


def test_outside_and_bad_points_give_outside_value() -> None:
    spec = esdf.EsdfSpec(size_cells=(20, 20), resolution_m=RES)
    params = esdf.EsdfParams(outside_distance_m=-3.0)
    w = build_mask(spec, blocky((20, 20), 0.1, np.random.default_rng(0)), params=params)
    pts = jnp.array([[-0.01, 1.0], [1.0, 2.01], [np.nan, 1.0], [np.inf, 0.5], [1.0, 1.0]])
    d, g = esdf.esdf_distance_and_gradient_jit(spec, w, pts)
    assert np.all(np.asarray(d)[:4] == -3.0)
    assert np.all(np.asarray(g)[:4] == 0.0)
    assert np.all(np.isfinite(np.asarray(g)))
    grads = jax.grad(lambda p: jnp.sum(esdf.esdf_distance(spec, w, p)))(pts)
    assert np.all(np.isfinite(np.asarray(grads)))
    with pytest.raises(ValueError, match="points must have shape"):
        esdf.esdf_distance(spec, w, jnp.zeros((3, 3)))


def test_rebuild_policy_and_shell() -> None:
    spec = esdf.EsdfSpec(size_cells=(30, 30), resolution_m=RES)
    params = esdf.EsdfParams(rebuild_distance_m=1.0)
    values = np.zeros((100, 100), np.int8)
    values[50, 50] = OCCUPIED
    grid = Grid2D(values=jnp.asarray(values), origin_xy_m=jnp.zeros(2), resolution_m=RES)
    m = esdf.EsdfMap(spec, params)
    assert bool(esdf.needs_rebuild(params, m.window, jnp.array([1.0, 1.0])))
    w, rebuilt = m.update(grid, [5.0, 5.0])
    assert rebuilt and bool(w.valid)
    assert float(m.distance([[5.05, 5.05]])[0]) == pytest.approx(-RES, abs=1e-5)  # obstacle cell
    _, rebuilt = m.update(grid, [5.5, 5.5])
    assert not rebuilt
    _, rebuilt = m.update(grid, [5.5, 5.5], force=True)
    assert rebuilt
    _, rebuilt = m.update(grid, [6.5, 5.5])
    assert rebuilt
    assert not bool(esdf.needs_rebuild(params, w, jnp.array([np.nan, 0.0]), True))
    with pytest.raises(ValueError, match="finite"):
        m.update(grid, [np.nan, 1.0])
    with pytest.raises(ValueError, match="shape"):
        m.update(grid, [1.0, 2.0, 3.0])
    coarse = Grid2D(values=grid.values, origin_xy_m=grid.origin_xy_m, resolution_m=0.2)
    with pytest.raises(ValueError, match="resolution"):
        m.update(coarse, [6.5, 5.5], force=True)


def test_nonfinite_centre_gives_invalid_window() -> None:
    spec = esdf.EsdfSpec(size_cells=(20, 20), resolution_m=RES)
    grid = Grid2D(values=jnp.zeros((40, 40), jnp.int8), origin_xy_m=jnp.zeros(2), resolution_m=RES)
    w = esdf.build_esdf_jit(spec, esdf.EsdfParams(), grid, jnp.array([np.nan, 1.0]))
    assert not bool(w.valid)
    assert np.all(np.isfinite(np.asarray(w.distance_m)))
    assert np.all(np.asarray(esdf.esdf_distance(spec, w, jnp.array([[0.5, 0.5]]))) == 0.0)


def test_bad_spec_and_mask() -> None:
    with pytest.raises(ValueError, match="size_cells"):
        esdf.EsdfSpec(size_cells=(1, 10))
    with pytest.raises(ValueError, match="size_cells"):
        esdf.EsdfSpec(size_cells=(10,))
    with pytest.raises(ValueError, match="resolution_m"):
        esdf.EsdfSpec(resolution_m=0.0)
    spec = esdf.EsdfSpec(size_cells=(20, 20), resolution_m=RES)
    with pytest.raises(ValueError, match="shape"):
        build_mask(spec, np.zeros((20, 21), bool))


def test_no_recompile_for_new_maps_and_params() -> None:
    spec = esdf.EsdfSpec(size_cells=(24, 24), resolution_m=RES)
    counter = TraceCounter(esdf.build_esdf_from_mask)
    f = jax.jit(counter, static_argnums=0)
    rng = np.random.default_rng(0)
    for i in range(3):
        params = esdf.EsdfParams(rebuild_distance_m=1.0 + i, max_distance_m=2.0 + i)
        f(spec, params, jnp.asarray(rng.random((24, 24)) < 0.1), jnp.zeros(2), jnp.zeros(2))
    assert counter.count == 1


def test_config_group_instantiates() -> None:
    with hydra.initialize_config_dir(str(ROOT / "configs"), version_base=None):
        node = hydra.compose(config_name=None, overrides=["+esdf=default"]).esdf
    spec, params = esdf.config_to_spec_params(node)
    assert spec.size_cells == (400, 400) and spec.resolution_m == pytest.approx(0.1)
    assert params.rebuild_distance_m > 0
