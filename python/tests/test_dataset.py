"""The Python dataset reader against the Rust reader (`ovexp-data sample`), and bad inputs."""

import json
import shutil

import numpy as np
import pytest

import ovexp
from conftest import run


def test_dataset_sample_equals_ovexp_data_sample(tiny_dataset, bins, tmp_path):
    ds = ovexp.Dataset(tiny_dataset)
    assert len(ds) > 0 and len(ds.categories) == 92 and ds.other == "other"
    assert sum(e["samples"] for e in ds.episodes) == len(ds)
    for i in [0, len(ds) - 1]:
        s = ds.sample(i)
        ep, snap = s["episode"], s["snapshot"]
        out = tmp_path / f"s{i}.safetensors"
        run([bins / "ovexp-data", "sample", tiny_dataset, "--episode", ep, "--snapshot", snap, "--out", out])
        ref, meta = ovexp.read_safetensors(out)
        for key in ["obstacle", "explored", "semantic", "ground_truth"]:
            assert s[key].dtype == np.uint8 and s[key].shape == ref[key].shape, key
            np.testing.assert_array_equal(s[key], ref[key], err_msg=key)
        assert meta["scene"] == s["scene"] and int(meta["step"]) == s["step"]
        assert json.loads(meta["categories"]) == ds.categories
        assert s["explored"].any() and s["semantic"].any()
        m = ds.map_size
        assert s["obstacle"].shape == (m, m) and s["trajectory"].shape[1] == 3
        assert s["trajectory"].shape[0] >= s["step"]


def test_sparse_samples_hold_the_dense_ones(tiny_dataset):
    ds = ovexp.Dataset(tiny_dataset)
    dense, sparse = ds.sample(1), ds.sample(1, sparse=True)
    for key in ["semantic", "ground_truth"]:
        cells, cats, vals = sparse[key]
        m = dense[key].shape[1]
        rebuilt = np.zeros_like(dense[key])
        rebuilt[cats.astype(int), cells // m, cells % m] = vals
        np.testing.assert_array_equal(rebuilt, dense[key])


def test_splits_iteration_and_indexing(tiny_dataset):
    ds = ovexp.Dataset(tiny_dataset)
    by_split = {s: ovexp.Dataset(tiny_dataset, split=s) for s in ds.splits}
    assert sum(len(d) for d in by_split.values()) == len(ds)
    for split, d in by_split.items():
        assert all(s["split"] == split for s in d)
    assert ds[-1]["snapshot"] == ds.sample(len(ds) - 1)["snapshot"]
    with pytest.raises(IndexError):
        ds.sample(len(ds))
    with pytest.raises(ValueError, match="no scene of split"):
        ovexp.Dataset(tiny_dataset, split="nonsense")
    assert ds.verify() == len(ds.episodes)


def test_bad_datasets_raise_naming_the_file(tiny_dataset, tmp_path):
    with pytest.raises(FileNotFoundError, match="manifest.json"):
        ovexp.Dataset(tmp_path / "missing")
    broken = tmp_path / "broken"
    shutil.copytree(tiny_dataset, broken)
    (broken / "manifest.json").write_text("{ not json")
    with pytest.raises(ValueError, match="manifest.json"):
        ovexp.Dataset(broken)
    truncated = tmp_path / "truncated"
    shutil.copytree(tiny_dataset, truncated)
    ds = ovexp.Dataset(truncated)
    shard = truncated / "shards" / json.loads((truncated / "manifest.json").read_text())["episodes"][0]["shard"]
    shard.write_bytes(shard.read_bytes()[:100])
    with pytest.raises(ValueError, match=r"shards/.*truncated"):
        ds.sample(0)
