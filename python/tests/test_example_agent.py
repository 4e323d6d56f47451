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
    env = ovexp.testing.StubHabitatEnv(house, goal="chair", seed=2, max_steps=5)
    obs = env.reset()
    h, w = env.camera["height"], env.camera["width"]
    assert obs["depth"].shape == (h, w, 1) and obs["depth"].dtype == np.float32
    assert obs["semantic_category"].shape == (h, w)
    assert env.categories[int(obs["objectgoal"][0])] == "chair"
    for a in [1, 2, 3, 1, 0]:
        obs = env.step(a)
    assert env.episode_over and env.get_metrics()["stopped"]
    st = env.sim.get_agent_state()
    assert st.position.shape == (3,) and st.rotation.shape == (4,)
