"""Task-map persistence: round trip, save after every success, crash safety, corrupt files."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

import get_jax.io
from get_jax.memory import gmm as G
from get_jax.memory import store as S

ROOT = Path(__file__).resolve().parents[2]
SPEC = G.GMMSpec(capacity=4, dim=3)
PARAMS = G.GMMParams(sigma_sq_per_size_m=0.2)


def fill(store: S.TaskMapStore, seed: int = 0, n: int = 6) -> None:
    rng = np.random.default_rng(seed)
    for t in range(n):
        name = ("chair", "door")[t % 2]
        store.record_success(name, rng.uniform(0, 10, 3), float(rng.uniform(0.3, 1.5)))


def assert_same(a: S.TaskMaps, b: S.TaskMaps) -> None:
    assert a.target_names == b.target_names and a.spec == b.spec
    for x, y in zip(
        (a.layers.weight, a.layers.mean_m, a.layers.cov_m2, a.layers.valid, a.layers.n_updates),
        (b.layers.weight, b.layers.mean_m, b.layers.cov_m2, b.layers.valid, b.layers.n_updates),
        strict=True,
    ):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))  # bit-exact round trip


def test_saved_after_every_success_and_round_trips(tmp_path):
    path = tmp_path / "maps.json"
    store = S.TaskMapStore(SPEC, PARAMS, path)
    store.record_success("chair", np.array([1.0, 2.0, 0.5]), 0.8)
    assert S.load_task_maps(path).target_names == ("chair",)
    fill(store)
    loaded = S.load_task_maps(path, SPEC)
    assert_same(loaded, store.snapshot())
    assert loaded.layers.weight.shape == (2, 4)
    reopened = S.TaskMapStore(SPEC, PARAMS, path)
    assert reopened.target_names == ("chair", "door")
    x = np.random.default_rng(1).uniform(0, 10, (50, 3))
    np.testing.assert_array_equal(reopened.log_density("door", x), store.log_density("door", x))
    assert np.all(store.log_density("sofa", x) == -np.inf)
    means, w = store.components("chair")
    assert means.shape[1] == 3 and np.all(np.diff(w) <= 0) and abs(w.sum() - 1) < 1e-6
    assert store.components("sofa")[0].shape == (0, 3)
    doc = json.loads(path.read_text())
    assert doc["schema"] == S.SCHEMA and doc["schema_version"] == S.SCHEMA_VERSION


def test_crash_between_write_and_rename_keeps_previous_maps(tmp_path, monkeypatch):
    path = tmp_path / "maps.json"
    store = S.TaskMapStore(SPEC, PARAMS, path)
    fill(store)
    before = S.load_task_maps(path)

    def crash(src, dst):
        raise OSError("simulated power loss before rename")

    monkeypatch.setattr(get_jax.io, "_replace", crash)
    with pytest.raises(OSError, match="simulated"):
        store.record_success("chair", np.array([9.0, 9.0, 9.0]), 1.0)
    with pytest.raises(OSError, match="simulated"):
        store.record_success("lamp", np.array([1.0, 1.0, 1.0]), 1.0)
    monkeypatch.undo()
    assert_same(S.load_task_maps(path), before)
    assert_same(store.snapshot(), before)  # memory was not changed by the failed saves
    assert [p.name for p in tmp_path.iterdir()] == ["maps.json"]


def test_process_killed_mid_save_keeps_previous_maps(tmp_path):
    """A real kill (os._exit) between write+fsync and rename: the temp file stays behind."""
    path = tmp_path / "maps.json"
    store = S.TaskMapStore(SPEC, PARAMS, path)
    fill(store)
    before = S.load_task_maps(path)
    script = textwrap.dedent(
        f"""
        import os, numpy as np
        import get_jax.io
        from get_jax.memory import gmm as G, store as S
        st = S.TaskMapStore(G.GMMSpec(capacity=4, dim=3), G.GMMParams(sigma_sq_per_size_m=0.2),
                            {str(path)!r})
        get_jax.io._replace = lambda src, dst: os._exit(17)
        st.record_success("chair", np.array([5.0, 5.0, 5.0]), 1.0)
        """
    )
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    rc = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=env, timeout=120).returncode
    assert rc == 17
    leftovers = [p for p in tmp_path.iterdir() if p.name != "maps.json"]
    assert len(leftovers) == 1 and leftovers[0].name.endswith(".tmp")  # the interrupted write
    assert_same(S.load_task_maps(path), before)
    assert S.TaskMapStore(SPEC, PARAMS, path).target_names == ("chair", "door")


def _saved(tmp_path) -> Path:
    path = tmp_path / "maps.json"
    fill(S.TaskMapStore(SPEC, PARAMS, path))
    return path


def _resign(doc: dict) -> bytes:
    import hashlib

    body = {k: v for k, v in doc.items() if k != "sha256"}
    doc["sha256"] = hashlib.sha256(S._canonical(body)).hexdigest()
    return json.dumps(doc).encode()


@pytest.mark.parametrize(
    "corrupt,match",
    [
        (lambda b: b[: len(b) // 2], "not valid JSON"),
        (lambda b: b"", "empty"),
        (lambda b: b"\x00\xff garbage", "not valid JSON"),
        (lambda b: b.replace(b'"n_updates": 3', b'"n_updates": 4', 1), "checksum mismatch"),
        (lambda b: b.replace(b'"schema_version": 2', b'"schema_version": 7'), "newer"),
        (lambda b: b.replace(b'"get_jax.task_maps"', b'"other"'), "schema is 'other'"),
    ],
)
def test_corrupt_files_fail_naming_file_and_problem(tmp_path, corrupt, match):
    path = _saved(tmp_path)
    path.write_bytes(corrupt(path.read_bytes()))
    with pytest.raises(S.TaskMapFileError, match=match) as e:
        S.load_task_maps(path)
    assert str(path) in str(e.value)
    with pytest.raises(S.TaskMapFileError):
        S.TaskMapStore(SPEC, PARAMS, path)  # never starts over silently


@pytest.mark.parametrize(
    "edit,match",
    [
        (lambda c: c["chair"].__setitem__("weight", [0.9, 0.9, 0.0, 0.0]), "sum to"),
        (lambda c: c["chair"].__setitem__("valid", [True]), "shape"),
        (lambda c: c["door"]["cov_m2"][0][0].__setitem__(0, -5.0), "positive definite"),
        (lambda c: c["door"].pop("n_overflow"), "expected keys"),
    ],
)
def test_validation_on_load_even_with_a_valid_checksum(tmp_path, edit, match):
    path = _saved(tmp_path)
    doc = json.loads(path.read_text())
    edit(doc["targets"])
    path.write_bytes(_resign(doc))
    with pytest.raises(S.TaskMapFileError, match=match) as e:
        S.load_task_maps(path)
    assert str(path) in str(e.value)


def test_spec_mismatch_is_refused(tmp_path):
    path = _saved(tmp_path)
    with pytest.raises(S.TaskMapFileError, match="differs"):
        S.TaskMapStore(G.GMMSpec(capacity=8, dim=3), PARAMS, path)


def test_empty_search_fades_and_saves(tmp_path):
    path = tmp_path / "maps.json"
    store = S.TaskMapStore(SPEC, G.GMMParams(sigma_sq_per_size_m=0.01, fade_rate=0.5), path)
    store.record_success("cup", np.array([0.0, 0.0, 0.0]), 1.0)
    store.record_success("cup", np.array([5.0, 0.0, 0.0]), 1.0)
    mask = store.record_empty_search("cup", np.array([[0.2, 0.0, 0.0], [np.nan] * 3]), 1.0)
    assert mask.sum() == 1
    _, w = S.load_task_maps(path).target_names, np.asarray(S.load_task_maps(path).layers.weight)
    np.testing.assert_allclose(np.sort(w[0][w[0] > 0]), [0.5, 0.5], rtol=1e-6)
    assert not store.record_empty_search("sofa", np.zeros((1, 3)), 1.0).any()


def test_bad_inputs_are_refused(tmp_path):
    store = S.TaskMapStore(SPEC, PARAMS, tmp_path / "m.json")
    with pytest.raises(ValueError, match="finite"):
        store.record_success("chair", np.array([np.nan, 0, 0]), 1.0)
    with pytest.raises(ValueError, match="3 finite"):
        store.record_success("chair", np.array([0.0, 0.0]), 1.0)
    with pytest.raises(ValueError, match="size_m"):
        store.record_success("chair", np.zeros(3), -1.0)
    with pytest.raises(ValueError, match="target must be a non-empty string"):
        store.record_success("", np.zeros(3), 1.0)
    with pytest.raises(ValueError, match="non-finite"):
        store.log_density("chair", np.array([[np.inf, 0, 0]]))
    assert not (tmp_path / "m.json").exists()  # nothing was recorded


def test_overflow_is_logged(tmp_path, caplog):
    store = S.TaskMapStore(G.GMMSpec(capacity=2, dim=3), G.GMMParams(sigma_sq_per_size_m=1e-3))
    for x in (0.0, 10.0, 20.0):
        store.record_success("box", np.array([x, 0.0, 0.0]), 1.0)
    assert int(store.layer("box").n_overflow) == 1
    assert "full" in caplog.text


def test_memory_config_group_instantiates(tmp_path):
    from hydra import compose, initialize_config_dir

    configs = ROOT / "configs"
    with initialize_config_dir(config_dir=str(configs), version_base="1.3"):
        cfg = compose(config_name=None, overrides=["+memory=default"])
    mem = dict(cfg.memory)
    mem["path"] = str(tmp_path / "from_cfg.json")
    store = S.TaskMapStore.from_config(mem)
    assert store.spec == G.GMMSpec(**cfg.memory.spec)
    store.record_success("chair", np.zeros(store.spec.dim), 0.5)
    assert (tmp_path / "from_cfg.json").exists()


def test_a_version_1_file_loads_with_its_layers_kept_and_saves_as_version_2(tmp_path):
    """Version 1 kept layers under "classes" (keyed by class name): they load under those names
    (nothing lost), and the next save writes version 2 with "targets"."""
    import hashlib
    import json

    path = _saved(tmp_path)
    doc = json.loads(path.read_text())
    body = {k: v for k, v in doc.items() if k != "sha256"}
    body["schema_version"] = 1
    body["classes"] = body.pop("targets")
    canon = json.dumps(body, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()
    path.write_text(json.dumps({**body, "sha256": hashlib.sha256(canon).hexdigest()}))
    old = S.load_task_maps(path)
    store = S.TaskMapStore(SPEC, PARAMS, path)
    assert store.target_names == old.target_names and len(old.target_names) > 0
    store.record_success("vehicle-3", np.zeros(3), 1.0)
    new = json.loads(path.read_text())
    assert new["schema_version"] == 2 and "classes" not in new
    assert set(new["targets"]) == {*old.target_names, "vehicle-3"}
