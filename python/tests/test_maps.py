"""Eq. 1 and Eq. 2 from Python against independent numpy implementations."""

import math

import numpy as np
import pytest

import ovexp


def eq1_numpy(sample, class_table):
    """Eq. 1 written out: per cell, the category confidences normalised to weights; explored
    cells with none are `other`; unexplored are 0."""
    sem = sample["semantic"].astype(np.float64)
    n, m, _ = sem.shape
    total = sem.sum(0)
    w = np.zeros((n + 1, m, m))
    has = total > 0
    w[:n, has] = sem[:, has] / total[has]
    w[n, (~has) & (sample["explored"] > 0)] = 1.0
    feats = np.einsum("kc,kij->cij", class_table.astype(np.float64), w)
    return np.concatenate([sample["obstacle"][None] / 255.0, sample["explored"][None] / 255.0, feats]).astype(np.float32)


def test_language_map_equals_eq1_in_numpy(tiny_dataset):
    ds = ovexp.Dataset(tiny_dataset)
    rng = np.random.default_rng(0)
    table = rng.standard_normal((len(ds.categories) + 1, 8)).astype(np.float32)
    for i in [0, len(ds) - 1]:
        s = ds.sample(i)
        lm = ovexp.language_map(s, table)
        assert lm.shape == (10, ds.map_size, ds.map_size) and lm.dtype == np.float32
        np.testing.assert_allclose(lm, eq1_numpy(s, table), atol=1e-5)
        np.testing.assert_allclose(ovexp.language_map(ds.sample(i, sparse=True), table), lm, atol=1e-6)


def test_language_map_through_an_embedding_table(tiny_dataset, checkpoint):
    ds = ovexp.Dataset(tiny_dataset)
    table = ovexp.EmbeddingTable(checkpoint.replace("epoch-000.safetensors", "table.bin"))
    s = ds.sample(0)
    lm = ovexp.language_map(s, table)
    np.testing.assert_allclose(lm, eq1_numpy(s, table.class_table(ds.categories, "other")), atol=1e-5)
    assert "chair" in table and table["chair"].shape == (16,)
    with pytest.raises(KeyError, match="nonexistent"):
        table["nonexistent"]


def backproject_numpy(depth, pose, feet, cam):
    """The pinhole written out (SemExp's depth_utils conventions): focal length from the HFOV,
    centre ((W-1)/2, (H-1)/2), camera `camera_height` above the feet, level, heading 0 = −z."""
    h, w = depth.shape
    f = (w / 2) / math.tan(math.radians(cam["hfov_degrees"]) / 2)
    v, u = np.mgrid[0:h, 0:w]
    xc, yc = (u - (w - 1) / 2) / f, ((h - 1) / 2 - v) / f
    x, z, hd = pose
    fwd, right = (-math.sin(hd), -math.cos(hd)), (math.cos(hd), -math.sin(hd))
    px = x + (fwd[0] + xc * right[0]) * depth
    pz = z + (fwd[1] + xc * right[1]) * depth
    py = feet + cam["camera_height"] + yc * depth
    ok = (depth >= cam["min_depth"]) & (depth <= cam["max_depth"])
    return px[ok], py[ok], pz[ok], np.flatnonzero(ok)


def test_vision_map_equals_eq2_in_numpy():
    rng = np.random.default_rng(1)
    cam = dict(width=40, height=30, hfov_degrees=79.0, camera_height=0.88, min_depth=0.5, max_depth=5.0)
    size, cell, dim = 200, 0.05, 6
    vm = ovexp.VisionMap(size, cell, camera=cam, encoder="test-features", center=(1.0, -0.5))
    mean = np.zeros((dim, size * size))
    count = np.zeros(size * size)
    for t in range(4):
        depth = rng.uniform(0.3, 5.5, (30, 40)).astype(np.float32)
        depth[rng.random((30, 40)) < 0.1] = 0.0
        feats = rng.standard_normal((15, 20, dim)).astype(np.float32)
        pose = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-3, 3))
        added = vm.update(feats, depth, pose, feet=0.0)
        px, py, pz, pix = backproject_numpy(depth, pose, 0.0, cam)
        col = np.floor((px - 1.0) / cell + size / 2).astype(int)
        row = np.floor((pz + 0.5) / cell + size / 2).astype(int)
        keep = (py >= 0.05) & (row >= 0) & (col >= 0) & (row < size) & (col < size)
        assert added == keep.sum()
        fv, fu = (pix // 40) * 15 // 30, (pix % 40) * 20 // 40
        for c, fi in zip(row[keep] * size + col[keep], fv[keep] * 20 + fu[keep]):
            mean[:, c] = (mean[:, c] * count[c] + feats.reshape(-1, dim)[fi]) / (count[c] + 1)
            count[c] += 1
    # cells on a bin boundary may differ by float rounding between the two implementations
    same = (vm.counts.reshape(-1) == count)
    assert same.mean() > 0.999, f"{(~same).sum()} cells differ"
    np.testing.assert_allclose(vm.features.reshape(dim, -1)[:, same], mean[:, same], atol=1e-4)
    assert vm.counts.sum() > 1000
    full = vm.to_map(background=np.ones(dim, np.float32))
    assert full.shape == (dim + 2, size, size)
    explored_only = (vm.explored > 0) & (vm.counts == 0)
    assert explored_only.any() and np.all(full[2:, explored_only] == 1.0)


def test_vision_map_from_simulator_frames_agrees_with_its_labels(house):
    """One-hot category features from our simulator's labelled frames: every cell that got
    features holds a mix of the categories its points showed."""
    sim = ovexp.testing.Simulator(house)
    n = len(sim.categories)
    vm = ovexp.VisionMap(480, 0.05, camera=json_camera(sim), encoder="one-hot")
    sim.reset(4)
    for a in ["turn_left"] * 12:
        o = sim.observe()
        feats = np.zeros(o["category"].shape + (n + 1,), np.float32)
        cat = o["category"].astype(int)
        feats[np.arange(cat.shape[0])[:, None], np.arange(cat.shape[1])[None], np.where(cat >= 0, cat, n)] = 1.0
        vm.update(feats, o["depth"], o["pose"], feet=o["feet"])
        sim.step(a)
    f = vm.features
    got = vm.counts > 0
    assert got.sum() > 500
    np.testing.assert_allclose(f[:, got].sum(0), 1.0, atol=1e-4)  # one-hot means sum to 1
    assert (f[:n, got].max(0) > 0).sum() > 50  # some cells see categories


def json_camera(sim):
    import json
    return json.loads(sim.camera_json)


def test_bad_vision_inputs_raise():
    vm = ovexp.VisionMap(64, 0.05, camera=dict(width=8, height=6))
    with pytest.raises(ValueError, match="height, width"):
        vm.update(np.zeros((6, 8, 3), np.float32), np.zeros((5, 8), np.float32), (0, 0, 0))
    vm.update(np.zeros((6, 8, 3), np.float32), np.ones((6, 8), np.float32), (0, 0, 0))
    with pytest.raises(ValueError, match="channels"):
        vm.update(np.zeros((6, 8, 4), np.float32), np.ones((6, 8), np.float32), (0, 0, 0))
    bad = np.zeros((6, 8, 3), np.float32)
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        vm.update(bad, np.ones((6, 8), np.float32), (0, 0, 0))
    with pytest.raises(ValueError, match="unknown keys"):
        ovexp.VisionMap(64, 0.05, camera=dict(fov=90))
    with pytest.raises(ValueError, match="empty"):
        ovexp.VisionMap(64, 0.05).features
