"""Predictor and Eq. 6 against `ovexp-eval`, the dense path against the categorical one."""

import numpy as np
import pytest

import ovexp
from conftest import SMALL_MODEL, run


def test_predict_equals_ovexp_eval_episode_prediction(bins, house, tmp_path):
    ds_categories = ovexp.testing.Simulator(house).categories
    ckpt = ovexp.testing.random_checkpoint(tmp_path / "ck", model=SMALL_MODEL, seed=5, categories=ds_categories)
    out = tmp_path / "episode"
    run([bins / "ovexp-eval", "episode", "--scene", house, "--goal", "chair", "--checkpoint", ckpt, "--max-steps", "40", "--seed", "2", "--out", out])
    saved, meta = ovexp.read_safetensors(out / "prediction.safetensors")
    sample = {
        "obstacle": saved["obstacle"],
        "explored": saved["explored"],
        "semantic": (saved["semantic_cells"], saved["semantic_categories"], saved["semantic_values"]),
    }
    p = ovexp.Predictor(ckpt)
    prob = p.predict(sample, "chair", center=int(meta["center_cell"]))
    assert prob.shape == saved["probabilities"].shape
    np.testing.assert_allclose(prob, saved["probabilities"], atol=1e-6)
    assert (prob > 0).sum() == p.window ** 2


def test_dense_language_map_path_equals_the_categorical_fast_path(tiny_dataset, checkpoint):
    ds = ovexp.Dataset(tiny_dataset)
    p = ovexp.Predictor(checkpoint)
    s = ds.sample(len(ds) - 1)
    lm = ovexp.language_map(s, p.class_table())
    for goal in ["chair", "bed"]:
        fast = p.predict(s, goal)
        dense = p.predict(lm, goal, center=s["agent_cell"])
        np.testing.assert_allclose(dense, fast, atol=1e-4)
    # a goal vector is a goal like a name
    np.testing.assert_allclose(p.predict(s, p.goal_embedding("chair")), p.predict(s, "chair"))


def test_predictor_rejects_bad_inputs(checkpoint, tmp_path):
    p = ovexp.Predictor(checkpoint)
    with pytest.raises(ValueError, match="16"):
        p.predict(np.zeros((18, 96, 96), np.float32), np.zeros(5, np.float32))
    with pytest.raises(ValueError, match=r"\(18, M, M\)"):
        p.predict(np.zeros((7, 96, 96), np.float32), "chair")
    with pytest.raises(KeyError, match="unicorn"):
        p.predict(np.zeros((18, 96, 96), np.float32), "unicorn")
    with pytest.raises(ValueError, match="outside"):
        p.predict(np.zeros((18, 96, 96), np.float32), "chair", center=(500, 0))
    with pytest.raises(FileNotFoundError, match="config.json"):
        ovexp.Predictor(tmp_path / "nothing.safetensors")
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "config.json").write_text(open(checkpoint.replace("epoch-000.safetensors", "config.json")).read())
    (bad / "epoch-000.safetensors").write_bytes(b"\x08\x00\x00\x00\x00\x00\x00\x00{}garbage")
    with pytest.raises(ValueError, match="epoch-000.safetensors"):
        ovexp.Predictor(bad / "epoch-000.safetensors")
    with pytest.raises(ValueError, match="cpu"):
        ovexp.Predictor(checkpoint, device="cuda")


def test_eq6_picks_the_likely_unexplored_cell_and_none_when_all_is_explored():
    m = 96
    obstacle = np.zeros((m, m), np.uint8)
    explored = np.zeros((m, m), np.uint8)
    explored[40:56, 40:56] = 255
    prob = np.full((m, m), 1e-3, np.float32)
    # likely cells inside the planning window (the explored box + 3 planning cells = 12 map cells)
    prob[62:66, 30:34] = 0.9
    r, c = ovexp.select_long_term_goal(prob, obstacle, explored, (48, 48))
    assert 60 <= r <= 68 and 28 <= c <= 36, (r, c)
    # a wall between the agent and the likely cells: the geodesic goes round it, still chosen
    obstacle[57:59, 28:52] = 255
    r2, c2 = ovexp.select_long_term_goal(prob, obstacle, explored, (48, 48))
    assert 60 <= r2 <= 68 and 28 <= c2 <= 36, (r2, c2)
    # λ small: the nearer cell wins over the likelier far one
    near = ovexp.select_long_term_goal(prob, obstacle, explored, (48, 48), lam=0.05)
    assert abs(near[0] - 48) + abs(near[1] - 48) < abs(r2 - 48) + abs(c2 - 48), near
    # beyond the window nothing is a goal (ovexp-eval's planning grid)
    far = np.full((m, m), 1e-3, np.float32)
    far[85:90, 5:10] = 0.9
    fr, fc = ovexp.select_long_term_goal(far, obstacle, explored, (48, 48))
    assert fr < 70 and fc > 26
    assert ovexp.select_long_term_goal(prob, obstacle, np.full((m, m), 255, np.uint8), (48, 48)) is None
    with pytest.raises(ValueError, match="NaN"):
        ovexp.select_long_term_goal(np.full((m, m), np.nan, np.float32), obstacle, explored, (48, 48))
    with pytest.raises(ValueError, match=r"\(M, M\)"):
        ovexp.select_long_term_goal(prob[:10], obstacle, explored, (48, 48))


def test_a_panic_reaches_python_as_a_runtime_error():
    with pytest.raises(RuntimeError, match="internal error"):
        ovexp._ovexp._panic_for_tests()


def test_pose_from_habitat_matches_the_simulators_heading(house):
    env = ovexp.testing.StubHabitatEnv(house, seed=7)
    env.reset()
    for a in ["turn_left", "move_forward", "turn_right", "turn_right"]:
        env.step(a)
        st = env.sim.get_agent_state()
        (x, z, h), feet = ovexp.pose_from_habitat(st.position, st.rotation)
        sx, sz, sh = env._sim.pose
        assert abs(x - sx) < 1e-5 and abs(z - sz) < 1e-5
        assert abs(np.angle(np.exp(1j * (h - sh)))) < 1e-5


def test_threads_predict_at_once_without_deadlock(checkpoint, tiny_dataset):
    import threading
    ds = ovexp.Dataset(tiny_dataset)
    p = ovexp.Predictor(checkpoint)
    s = ds.sample(0, sparse=True)
    want = p.predict(s, "chair")
    results, errors = [], []

    def work():
        try:
            for _ in range(3):
                results.append(p.predict(s, "chair"))
                p.categories  # a getter while another thread computes
        except Exception as e:  # pragma: no cover - reported below
            errors.append(e)

    threads = [threading.Thread(target=work) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=60)
    assert not any(t.is_alive() for t in threads), "deadlock"
    assert not errors and len(results) == 9
    for r in results:
        np.testing.assert_array_equal(r, want)


def test_nasty_inputs_raise_value_errors_not_crashes(checkpoint):
    p = ovexp.Predictor(checkpoint)
    m = 96
    planes = dict(obstacle=np.zeros((m, m), np.uint8), explored=np.zeros((m, m), np.uint8))
    with pytest.raises(ValueError, match="same grid"):
        p.predict(dict(planes, semantic=np.zeros((92, m - 1, m - 1), np.uint8)), "chair")
    with pytest.raises(ValueError, match="COO values"):
        p.predict(dict(planes, semantic=(np.array([1]), np.array([0]), np.array([300]))), "chair")
    with pytest.raises(ValueError, match="outside"):
        p.predict(dict(planes, semantic=(np.array([m * m + 5]), np.array([0]), np.array([9]))), "chair")
    with pytest.raises(ValueError, match="both be"):
        p.predict(dict(obstacle=np.zeros((m, m), np.uint8), explored=np.zeros((1, m * m), np.uint8), semantic=np.zeros((92, m, m), np.uint8)), "chair")
    with pytest.raises(ValueError, match="None"):
        ovexp.select_long_term_goal(np.zeros((m, m), np.float32), planes["obstacle"], planes["explored"], None)
    with pytest.raises(ValueError, match="exclude_radius"):
        ovexp.select_long_term_goal(np.zeros((m, m), np.float32), planes["obstacle"], planes["explored"], (48, 48), exclude_radius=1e30)
    with pytest.raises(MemoryError, match="GB"):
        ovexp.VisionMap(16384, 0.05, dim=2048)
    with pytest.raises(ValueError, match="footprint_radius"):
        ovexp.VisionMap(64, 0.05, dim=3, map_config=dict(footprint_radius=1e30))
    vm = ovexp.VisionMap(64, 0.05, dim=3, camera=dict(width=8, height=6))
    with pytest.raises(ValueError, match="finite"):
        vm.update(np.zeros((6, 8, 3), np.float32), np.ones((6, 8), np.float32), (np.nan, 0, 0))
    with pytest.raises(ValueError):
        ovexp.VisionMap(0, 0.05)
    nav = ovexp.Navigator()
    with pytest.raises(ValueError, match="finite"):
        nav.act(dict(planes, cell=0.05, map_center=(0, 0)), (0.0, 0.0, float("nan")), (40, 40))
    with pytest.raises(ValueError, match="crop"):
        ovexp.testing.random_checkpoint(".", model=dict(crop=0))
