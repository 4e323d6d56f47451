"""The habitat-lab example agent runs its loop against the stub environment."""

import importlib.util
import json
import subprocess
import sys
from pathlib import Path

import numpy as np

import ovexp
import ovexp.testing

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "habitat_agent.py"


def load_example():
    spec = importlib.util.spec_from_file_location("habitat_agent", EXAMPLE)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_example_agent_maps_predicts_and_moves_in_the_stub_environment(house, tmp_path):
    mod = load_example()
    r = mod.run_stub(None, house, steps=40, seed=1)
    assert r["steps"] == 40 or r["stopped"]
    assert r["long_term_goals"] >= 3, r  # a goal every 10 steps
    assert r["explored_cells"] > 2000, r
    assert r["path_length"] > 0.0, r


def test_example_agent_command_line_prints_json(house):
    out = subprocess.run([sys.executable, str(EXAMPLE), "--scene", house, "--steps", "12", "--json"], capture_output=True, text=True, check=True)
    r = json.loads(out.stdout.strip().splitlines()[-1])
    assert r["steps"] == 12 and r["goal"] in ovexp.testing.Simulator(house).present_categories


def test_stub_environment_speaks_habitats_interface(house):
    env = ovexp.testing.StubHabitatEnv(house, goal="chair", seed=2, max_steps=6)
    obs = env.reset()
    h, w = env.camera["height"], env.camera["width"]
    assert obs["depth"].shape == (h, w, 1) and obs["depth"].dtype == np.float32
    assert 0.0 <= obs["depth"].min() and obs["depth"].max() <= 1.0  # normalised, as habitat's default
    assert obs["semantic_category"].shape == (h, w)
    assert env.categories[int(obs["objectgoal"][0])] == "chair"
    assert np.allclose(obs["gps"], 0.0) and abs(obs["compass"][0]) < 1e-6
    (x0, z0, h0) = env._sim.pose
    # forward steps: gps[0] (forward) grows by 0.25 m a step while gps[1] (right) stays 0
    moved = 0
    for _ in range(2):
        before = env._sim.pose
        obs = env.step(1)
        moved += np.hypot(env._sim.pose[0] - before[0], env._sim.pose[1] - before[1])
    assert abs(obs["gps"][0] - moved) < 1e-4 and abs(obs["gps"][1]) < 1e-4
    # a left turn: compass +30° (counter-clockwise, relative to the start)
    obs = env.step(2)
    assert abs(obs["compass"][0] - np.radians(30)) < 1e-4
    # after it, a forward step goes to the left: gps[1] (right) decreases
    before_right = obs["gps"][1]
    before = env._sim.pose
    obs = env.step(1)
    if np.hypot(env._sim.pose[0] - before[0], env._sim.pose[1] - before[1]) > 0.1:
        assert obs["gps"][1] < before_right
    obs = env.step(0)
    assert env.episode_over and env.get_metrics()["stopped"]
    st = env.sim.get_agent_state()
    assert st.position.shape == (3,) and st.rotation.shape == (4,)
    assert len(env.current_episode.start_rotation) == 4


def test_the_agent_asks_for_features_and_a_detector_outside_the_stub(house, tmp_path):
    mod = load_example()
    env = ovexp.testing.StubHabitatEnv(house, seed=1)
    ckpt = ovexp.testing.random_checkpoint(tmp_path / "ck", model=dict(embed_dim=16, patch=16, patch_dim=32, hidden=16, heads=2, feed_forward=32, crop=64), categories=env.categories)
    agent = mod.OVExpAgent(ckpt, goal_names=env.categories, camera=env.camera)
    obs = env.reset()
    del obs["semantic_category"]
    import pytest
    with pytest.raises(ValueError, match="feature_fn"):
        agent.act(obs)


def test_depth_from_habitat_undoes_normalisation_and_drops_clipped_pixels():
    d = np.array([[0.0, 0.5, 1.0], [0.1, 0.9, 0.9999]], np.float32)[:, :, None]
    m = ovexp.depth_from_habitat(d, 0.5, 5.0, normalized=True)
    np.testing.assert_allclose(m, [[0.0, 2.75, 0.0], [0.95, 4.55, 0.0]], atol=1e-5)
    raw = ovexp.depth_from_habitat(np.array([[0.5, 2.0, 5.0]]), 0.5, 5.0, normalized=False)
    np.testing.assert_allclose(raw, [[0.0, 2.0, 0.0]])
