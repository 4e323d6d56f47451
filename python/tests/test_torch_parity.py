"""`ovexp.torch.GoalPredictor` (PyTorch) against the Rust model behind `ovexp.Predictor`: the same
checkpoint gives the same logits on a crop and the same probabilities over a whole map, and the
PyTorch loader refuses checkpoints that do not match their config, naming the file.

Skipped where torch is not installed (`ovexp.torch` needs it; `ovexp` itself does not).
"""

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")

import ovexp  # noqa: E402
import ovexp.testing  # noqa: E402
from ovexp.torch import DEFAULT_CONFIG, GoalPredictor, load_safetensors, save_safetensors  # noqa: E402

TOL = 1e-4

# A small model of the default architecture (patch 8 needs strides multiplying to 8).
SMALL = dict(embed_dim=16, patch=8, patch_dim=32, hidden=16, heads=2, feed_forward=32, crop=32, up_strides=[2, 4])

CONFIGS = {
    # (a) the paper's model, small
    "plain": SMALL,
    # (b) 10 cm input, goal-affinity channels, the room head
    "stride2_affinity_rooms": dict(SMALL, input_stride=2, affinity_channels=4, room_head=True, decoder_channels=[16, 8]),
    # GELU, three layers and both initialisation options
    "gelu_init_options": dict(SMALL, activation="gelu", layers=3, output_prior=0.01, film_gamma_bias=1.0, decoder_channels=[16, 8]),
}


@pytest.fixture(scope="module", params=sorted(CONFIGS))
def rust_checkpoint(request, tmp_path_factory):
    """(name, model config, checkpoint path) of a Rust-initialised random checkpoint."""
    name = request.param
    out = tmp_path_factory.mktemp(name)
    path = ovexp.testing.random_checkpoint(str(out), model=dict(CONFIGS[name]), seed=1)
    return name, CONFIGS[name], str(path)


def map_like(rng, c, m, classes=6):
    """A dense language map `(C+2, m, m)` float32 that looks like one: obstacle and explored in
    {0, 1} (obstacles only where explored), each explored cell one class or an even mix of two,
    its feature the class-weighted sum of unit class embeddings; and the class table `[K, C]`."""
    table = rng.normal(size=(classes, c))
    table /= np.linalg.norm(table, axis=1, keepdims=True)
    explored = (rng.random((m, m)) < 0.7).astype(np.float64)
    obstacle = (rng.random((m, m)) < 0.15) * explored
    weights = np.zeros((m, m, classes))
    a, b = rng.integers(0, classes, (m, m)), rng.integers(0, classes, (m, m))
    mixed = rng.random((m, m)) < 0.2
    rows, cols = np.indices((m, m))
    weights[rows, cols, a] += np.where(mixed, 0.5, 1.0)
    weights[rows, cols, b] += np.where(mixed, 0.5, 0.0)
    weights *= explored[:, :, None] * (rng.random((m, m)) < 0.6)[:, :, None]  # some explored cells hold nothing
    features = weights @ table  # [m, m, C]
    x = np.concatenate([obstacle[None], explored[None], features.transpose(2, 0, 1)]).astype(np.float32)
    return x, table.astype(np.float32)


def goal_of(rng, table, k=0, noise=0.05):
    g = table[k] + noise * rng.normal(size=table.shape[1])
    return (g / np.linalg.norm(g)).astype(np.float32)


def max_diff(a, b):
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    assert a.shape == b.shape, (a.shape, b.shape)
    return float(np.abs(a - b).max())


def test_state_dict_matches_the_checkpoint_names_and_shapes(rust_checkpoint):
    name, cfg, path = rust_checkpoint
    tensors = load_safetensors(path)
    ours = GoalPredictor(**cfg).state_dict()
    assert sorted(tensors) == sorted(ours)
    for k, v in ours.items():
        assert list(tensors[k].shape) == list(v.shape), k
        assert tensors[k].dtype == np.float32, k
    if cfg.get("affinity_channels"):
        assert "affinity.embed.weight" in tensors
    assert ("decoder.rooms.weight" in tensors) == bool(cfg.get("room_head"))


def test_the_deterministic_initial_values_equal_rusts(rust_checkpoint):
    """Parameters Rust initialises to fixed values (norms, zero attention biases, the affinity's α
    and c, and the `output_prior` / `film_gamma_bias` options) start at the same values here."""
    name, cfg, path = rust_checkpoint
    rust = load_safetensors(path)
    ours = {k: v.numpy() for k, v in GoalPredictor(**cfg).state_dict().items()}
    fixed = [k for k in ours if ".norm" in k or k.endswith("in_proj_bias") or k.endswith("out_proj.bias") or k in ("affinity.alpha", "affinity.c")]
    if cfg.get("output_prior") is not None:
        fixed.append("decoder.up2.bias")
        p = cfg["output_prior"]
        assert abs(float(rust["decoder.up2.bias"][0]) - math.log(p / (1 - p))) < 1e-5
    if cfg.get("film_gamma_bias") is not None:
        fixed.append("film.gamma.bias")
    for k in fixed:
        np.testing.assert_allclose(ours[k], rust[k], rtol=0, atol=1e-6, err_msg=k)


def test_logits_equal_the_rust_models(rust_checkpoint):
    name, cfg, path = rust_checkpoint
    rng = np.random.default_rng(11)
    c, crop = cfg["embed_dim"], cfg["crop"]
    rust = ovexp.Predictor(path)
    model = GoalPredictor.from_checkpoint(path)
    assert not model.training
    worst = 0.0
    for trial in range(3):
        x, table = map_like(rng, c, crop)
        g = goal_of(rng, table, k=trial)
        theirs = np.asarray(rust.logits(x, g))
        assert theirs.shape == (crop, crop) and theirs.dtype == np.float32
        with torch.no_grad():
            ours = model(torch.from_numpy(x)[None], torch.from_numpy(g)[None])[0, 0].numpy()
        assert np.isfinite(ours).all()
        assert ours.std() > 0, "a constant prediction compares nothing"
        worst = max(worst, max_diff(ours, theirs))
    print(f"[{name}] max |logit diff| = {worst:.3g}")
    assert worst <= TOL, f"{name}: logits differ by {worst}"


def test_whole_map_probabilities_equal_the_rust_predictors(rust_checkpoint):
    name, cfg, path = rust_checkpoint
    rng = np.random.default_rng(12)
    model = GoalPredictor.from_checkpoint(path)
    rust = ovexp.Predictor(path)
    window = model.window
    assert window == cfg["crop"] * cfg.get("input_stride", 1)
    m = window + 18
    lang, table = map_like(rng, cfg["embed_dim"], m)
    g = goal_of(rng, table, k=1)
    worst = 0.0
    for center in [(m // 2, m // 2 + 3), (0, 0), (m - 1, 5), (7, m - 2)]:
        theirs = np.asarray(rust.predict(lang, g, center=center))
        ours = model.predict(lang, g, center).numpy()
        assert ours.shape == theirs.shape == (m, m)
        # the window: placed as crop_window places it, everything outside it 0
        r0 = min(max(center[0] - window // 2, 0), m - window)
        c0 = min(max(center[1] - window // 2, 0), m - window)
        inside = np.zeros((m, m), bool)
        inside[r0:r0 + window, c0:c0 + window] = True
        assert (ours[~inside] == 0).all() and (ours[inside] > 0).all()
        assert (theirs[~inside] == 0).all()
        worst = max(worst, max_diff(ours, theirs))
    print(f"[{name}] max |probability diff| over the map = {worst:.3g}")
    assert worst <= TOL, f"{name}: probabilities differ by {worst}"


def test_the_input_window_reads_blocks_at_the_input_stride(rust_checkpoint):
    name, cfg, path = rust_checkpoint
    model = GoalPredictor.from_checkpoint(path)
    s, crop, window = model.input_stride, model.crop, model.window
    rng = np.random.default_rng(13)
    m = window + 10
    lang, _ = map_like(rng, cfg["embed_dim"], m)
    x = model.input_window(lang, (3, m - 4)).numpy()
    assert x.shape == (cfg["embed_dim"] + 2, crop, crop)
    r0, c0 = 0, m - window
    block = lang[:, r0:r0 + window, c0:c0 + window].reshape(-1, crop, s, crop, s).mean(axis=(2, 4))
    assert max_diff(x, block) <= 1e-6
    # a flat cell index is the same centre
    assert np.array_equal(model.input_window(lang, 3 * m + m - 4).numpy(), x)


def test_a_checkpoint_written_here_loads_in_rust(rust_checkpoint, tmp_path):
    """Our safetensors writer against the Rust reader: changed weights written here give the
    Rust predictor the same logits as the module."""
    name, cfg, path = rust_checkpoint
    copy = copy_run(path, tmp_path)
    model = GoalPredictor.from_checkpoint(path)
    with torch.no_grad():
        for p in model.parameters():
            p.mul_(1.25)
    save_safetensors(copy, model.state_dict(), metadata={"format": "pt"})
    rng = np.random.default_rng(14)
    x, table = map_like(rng, cfg["embed_dim"], cfg["crop"])
    g = goal_of(rng, table)
    with torch.no_grad():
        ours = model(torch.from_numpy(x)[None], torch.from_numpy(g)[None])[0, 0].numpy()
    assert max_diff(ours, np.asarray(ovexp.Predictor(str(copy)).logits(x, g))) <= TOL


def copy_run(path, tmp_path):
    """A copy of the checkpoint and its config.json in `tmp_path`; the copy's checkpoint path."""
    src = Path(path)
    shutil.copy(src.with_name("config.json"), tmp_path / "config.json")
    dst = tmp_path / src.name
    shutil.copy(src, dst)
    return dst


@pytest.fixture(scope="module")
def plain_checkpoint(tmp_path_factory):
    out = tmp_path_factory.mktemp("plain-errors")
    return str(ovexp.testing.random_checkpoint(str(out), model=dict(CONFIGS["plain"]), seed=1))


def test_a_missing_tensor_is_named_with_the_file(plain_checkpoint, tmp_path):
    copy = copy_run(plain_checkpoint, tmp_path)
    tensors = load_safetensors(copy)
    del tensors["decoder.up2.bias"]
    save_safetensors(copy, tensors)
    with pytest.raises(ValueError) as e:
        GoalPredictor.from_checkpoint(copy)
    assert str(copy) in str(e.value) and "decoder.up2.bias" in str(e.value) and "missing" in str(e.value)
    # not strict: the rest loads, the missing bias keeps its initial value
    model = GoalPredictor.from_checkpoint(copy, strict=False)
    assert torch.equal(model.decoder.up1.weight, torch.from_numpy(tensors["decoder.up1.weight"]))


def test_an_unexpected_tensor_is_named_with_the_file(plain_checkpoint, tmp_path):
    copy = copy_run(plain_checkpoint, tmp_path)
    tensors = load_safetensors(copy)
    tensors["decoder.rooms.weight"] = np.zeros((10, 32, 1, 1), np.float32)
    save_safetensors(copy, tensors)
    with pytest.raises(ValueError) as e:
        GoalPredictor.from_checkpoint(copy)
    assert str(copy) in str(e.value) and "decoder.rooms.weight" in str(e.value) and "unexpected" in str(e.value)
    GoalPredictor.from_checkpoint(copy, strict=False)


def test_a_wrong_shape_is_named_with_the_file(plain_checkpoint, tmp_path):
    copy = copy_run(plain_checkpoint, tmp_path)
    tensors = load_safetensors(copy)
    tensors["pos_embed"] = tensors["pos_embed"][:-1]
    save_safetensors(copy, tensors)
    for strict in (True, False):
        with pytest.raises(ValueError) as e:
            GoalPredictor.from_checkpoint(copy, strict=strict)
        msg = str(e.value)
        assert str(copy) in msg and "pos_embed" in msg and "[15, 32]" in msg and "[16, 32]" in msg, msg


def test_nan_weights_are_refused(plain_checkpoint, tmp_path):
    copy = copy_run(plain_checkpoint, tmp_path)
    tensors = load_safetensors(copy)
    tensors["film.h.weight"][0, 0] = np.nan
    save_safetensors(copy, tensors)
    with pytest.raises(ValueError, match="film.h.weight holds NaN"):
        GoalPredictor.from_checkpoint(copy)


def test_broken_files_are_named(plain_checkpoint, tmp_path):
    copy = copy_run(plain_checkpoint, tmp_path)
    with pytest.raises(FileNotFoundError, match="nothing.safetensors"):
        GoalPredictor.from_checkpoint(tmp_path / "nothing.safetensors")
    data = copy.read_bytes()
    copy.write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match="not a safetensors checkpoint.*truncated") as e:
        GoalPredictor.from_checkpoint(copy)
    assert str(copy) in str(e.value)
    copy.write_bytes(b"\x05\x00\x00\x00\x00\x00\x00\x00{nope")
    with pytest.raises(ValueError, match="not JSON"):
        GoalPredictor.from_checkpoint(copy)
    copy.write_bytes(data)
    (tmp_path / "config.json").write_text("{ not json")
    with pytest.raises(ValueError, match="config.json: not a checkpoint config"):
        GoalPredictor.from_checkpoint(copy)
    (tmp_path / "config.json").unlink()
    with pytest.raises(FileNotFoundError, match="config.json"):
        GoalPredictor.from_checkpoint(copy)


def test_unknown_config_keys_are_refused(plain_checkpoint, tmp_path):
    with pytest.raises(TypeError) as e:
        GoalPredictor(**CONFIGS["plain"], bogus_key=1)
    msg = str(e.value)
    assert "bogus_key" in msg and all(k in msg for k in DEFAULT_CONFIG), msg
    copy = copy_run(plain_checkpoint, tmp_path)
    cfg_path = tmp_path / "config.json"
    meta = json.loads(cfg_path.read_text())
    meta["model"]["bogus_key"] = 3
    cfg_path.write_text(json.dumps(meta))
    with pytest.raises(ValueError) as e:
        GoalPredictor.from_checkpoint(copy)
    assert str(cfg_path) in str(e.value) and "bogus_key" in str(e.value)


def test_every_config_key_of_the_checkpoint_is_known(plain_checkpoint):
    """`config.json["model"]` as Rust writes it: every ModelConfig field, each a keyword here with
    Rust's default."""
    meta = json.loads(Path(plain_checkpoint).with_name("config.json").read_text())
    assert set(meta["model"]) == set(DEFAULT_CONFIG)
    GoalPredictor(**meta["model"])
    # the defaults are Rust's: a config with only the small sizes given fills in the rest alike
    for k, v in DEFAULT_CONFIG.items():
        if k not in CONFIGS["plain"]:
            got = meta["model"][k]
            assert (list(v) if isinstance(v, tuple) else v) == got, k


def test_invalid_values_are_refused_naming_the_field():
    with pytest.raises(ValueError, match="model.up_strides"):
        GoalPredictor(**dict(CONFIGS["plain"], up_strides=[4, 4]))
    with pytest.raises(ValueError, match="model.output_prior"):
        GoalPredictor(**dict(CONFIGS["plain"], output_prior=1.0))
    with pytest.raises(ValueError, match="model.activation"):
        GoalPredictor(**dict(CONFIGS["plain"], activation="swish"))
