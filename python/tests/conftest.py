"""Shared fixtures: the toolkit's binaries (built by `cargo build`), a tiny generated dataset,
a seeded random checkpoint over its categories, a procedural house."""

import os
import shutil
import subprocess
from pathlib import Path

import pytest

import ovexp
import ovexp.testing

REPO = Path(__file__).resolve().parents[2]


def _bin_dir():
    candidates = []
    if os.environ.get("OVEXP_BIN_DIR"):
        candidates.append(Path(os.environ["OVEXP_BIN_DIR"]))
    if os.environ.get("CARGO_TARGET_DIR"):
        candidates.append(Path(os.environ["CARGO_TARGET_DIR"]) / "debug")
    candidates.append(REPO / "target" / "debug")
    for c in candidates:
        if (c / "ovexp-data").exists() and (c / "ovexp-eval").exists():
            return c
    return None


@pytest.fixture(scope="session")
def bins():
    """The folder holding ovexp-data and ovexp-eval. CI (OVEXP_REQUIRE_BINARIES=1) fails
    without them; elsewhere the tests that need them skip."""
    d = _bin_dir()
    if d is None:
        msg = "ovexp-data / ovexp-eval not found: run `cargo build --bins` first (or set OVEXP_BIN_DIR)"
        if os.environ.get("OVEXP_REQUIRE_BINARIES"):
            pytest.fail(msg)
        pytest.skip(msg)
    return d


def run(cmd, **kw):
    r = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)
    assert r.returncode == 0, f"{cmd} failed ({r.returncode}):\n{r.stdout}\n{r.stderr}"
    return r


@pytest.fixture(scope="session")
def tiny_dataset(bins, tmp_path_factory):
    """Two procedural houses, one 100-step episode each, 240² maps (generated in a few seconds)."""
    out = tmp_path_factory.mktemp("data") / "maps"
    run([bins / "ovexp-data", "generate", "--houses", "2", "--episodes-per-scene", "1", "--steps", "100", "--map-size", "240", "--threads", "2", "--out", out])
    return out


@pytest.fixture(scope="session")
def house(tmp_path_factory):
    return ovexp.testing.synth_house(tmp_path_factory.mktemp("houses"), seed=1, index=0)


SMALL_MODEL = dict(embed_dim=16, patch=16, patch_dim=32, hidden=16, heads=2, feed_forward=32, crop=64)


@pytest.fixture(scope="session")
def checkpoint(tiny_dataset, tmp_path_factory):
    """A seeded random checkpoint over the dataset's 92 categories (window 64 cells)."""
    ds = ovexp.Dataset(tiny_dataset)
    return ovexp.testing.random_checkpoint(tmp_path_factory.mktemp("ckpt"), model=SMALL_MODEL, seed=3, categories=ds.categories)
