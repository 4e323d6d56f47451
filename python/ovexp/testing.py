"""Fixtures for tests and examples: seeded random checkpoints, procedural houses, and a stub of
habitat-lab's ObjectNav environment fed by the toolkit's own simulator (habitat-sim is not
needed): the interface an agent written for habitat-lab sees, with our depth camera and
per-pixel category labels standing in for RGB + a segmenter.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from typing import Any, Dict, List, Optional, Sequence, Union

import numpy as np

from . import _ovexp

__all__ = ["random_checkpoint", "synth_house", "Simulator", "StubHabitatEnv", "AgentState", "Episode"]


def random_checkpoint(out: Union[str, os.PathLike], model: Optional[Dict[str, Any]] = None, seed: int = 0, categories: Optional[Sequence[str]] = None) -> str:
    """Writes a seeded, untrained checkpoint of the Rust model under `out`
    (`epoch-000.safetensors`, `config.json`, `table.bin` of seeded unit vectors for
    `categories` + `other`; default six ObjectNav categories) and returns its path. `model`
    overrides ModelConfig fields (embed_dim, patch, crop, input_stride, affinity_channels, …)."""
    return _ovexp.random_checkpoint(os.fspath(out), json.dumps(model or {}), int(seed), list(categories) if categories is not None else None)


def synth_house(out: Union[str, os.PathLike], seed: int = 1, index: int = 0) -> str:
    """Writes procedural house `index` of `seed` (HM3DSem `.semantic.glb` + `.semantic.txt`)
    under `out`; returns its folder."""
    return _ovexp.synth_house(os.fspath(out), int(seed), int(index))


Simulator = _ovexp.Simulator

# habitat-lab's ObjectNav action space (HabitatSimActions): 0 stop, 1 forward, 2 left, 3 right.
ACTIONS = ["stop", "move_forward", "turn_left", "turn_right"]


@dataclass
class AgentState:
    """What `habitat_sim.Simulator.get_agent_state()` returns, as far as agents read it:
    `position` [x, y, z] (y = feet) and `rotation` [x, y, z, w] (yaw about +y)."""

    position: np.ndarray
    rotation: np.ndarray


@dataclass
class Episode:
    """The fields of habitat-lab's ObjectGoalNavEpisode that agents read."""

    episode_id: str
    scene_id: str
    object_category: str
    start_position: List[float]
    start_rotation: List[float]


class _StubSim:
    def __init__(self, sim: Any):
        self._sim = sim

    def get_agent_state(self) -> AgentState:
        x, z, h = self._sim.pose
        return AgentState(position=np.array([x, self._sim.feet, z], dtype=np.float32), rotation=np.array([0.0, math.sin(h / 2), 0.0, math.cos(h / 2)], dtype=np.float32))


class StubHabitatEnv:
    """A stand-in for `habitat.Env` on an ObjectNav task, over one scene.

    - `reset()` → observations; `step(action)` (an int of habitat's action space, a name, or
      `{"action": …}`) → observations; `episode_over`; `current_episode.object_category`;
      `sim.get_agent_state()`; `get_metrics()` (steps, stopped, path length).
    - observations, as habitat-lab's ObjectNav sensors give them:
      - `depth` (H, W, 1) float32: clipped to [min_depth, max_depth] (a pixel with no return
        reads min_depth, as habitat-sim's 0 clipped) and, with `normalize_depth` (habitat's
        default), scaled to [0, 1];
      - `semantic_category` (H, W) int16: category index into `categories`, -1 = none (habitat's
        semantic sensor gives instance ids, which users map to categories);
      - `objectgoal` [index of the goal category in `categories`];
      - `gps` [forward, right] of the agent from its start, in the start's frame, and `compass`
        [heading − start heading] (radians, counter-clockwise): habitat-lab's EpisodicGPSSensor
        and EpisodicCompassSensor.
    """

    def __init__(self, scene: Union[str, os.PathLike], goal: Optional[str] = None, seed: int = 0, max_steps: int = 500, camera: Optional[Dict[str, Any]] = None, normalize_depth: bool = True):
        self._sim = _ovexp.Simulator(os.fspath(scene), 0, json.dumps(camera) if camera else None)
        self.categories: List[str] = self._sim.categories
        present = self._sim.present_categories
        if goal is None:
            goal = next((c for c in ("chair", "bed", "toilet", "sofa", "plant", "tv_monitor") if c in present), present[0])
        if goal not in present:
            raise ValueError(f"{os.fspath(scene)} holds no {goal!r}; it holds {present}")
        self.goal = goal
        self.seed = seed
        self.max_steps = max_steps
        self.sim = _StubSim(self._sim)
        self.camera = json.loads(self._sim.camera_json)
        self.normalize_depth = normalize_depth
        self.current_episode = Episode(str(seed), os.fspath(scene), goal, [], [])
        self.episode_over = True
        self._steps = 0
        self._path = 0.0

    def reset(self) -> Dict[str, Any]:
        x, z, h = self._sim.reset(self.seed)
        self._start = (x, z, h)
        self.current_episode.start_position = [x, self._sim.feet, z]
        self.current_episode.start_rotation = [0.0, math.sin(h / 2), 0.0, math.cos(h / 2)]
        self.episode_over = False
        self._steps, self._path, self._stopped = 0, 0.0, False
        return self._observations()

    def step(self, action: Union[int, str, Dict[str, Any]]) -> Dict[str, Any]:
        if self.episode_over:
            raise RuntimeError("the episode is over: call reset()")
        if isinstance(action, dict):
            action = action["action"]
        name = ACTIONS[action] if isinstance(action, (int, np.integer)) else str(action)
        before = self._sim.pose
        self._sim.step(name)
        after = self._sim.pose
        self._path += math.hypot(after[0] - before[0], after[1] - before[1])
        self._steps += 1
        if name == "stop":
            self._stopped = True
        self.episode_over = self._stopped or self._steps >= self.max_steps
        return self._observations()

    def get_metrics(self) -> Dict[str, Any]:
        return {"steps": self._steps, "stopped": self._stopped, "path_length": self._path}

    def _observations(self) -> Dict[str, Any]:
        o = self._sim.observe()
        x, z, h = o["pose"]
        x0, z0, h0 = self._start
        # the displacement in the start's frame: rotated by −h0 about +y
        dx, dz = x - x0, z - z0
        xs, zs = dx * math.cos(h0) - dz * math.sin(h0), dx * math.sin(h0) + dz * math.cos(h0)
        lo, hi = self.camera["min_depth"], self.camera["max_depth"]
        depth = np.clip(o["depth"], lo, hi)
        if self.normalize_depth:
            depth = (depth - lo) / (hi - lo)
        return {
            "depth": depth[:, :, None].astype(np.float32),
            "semantic_category": o["category"],
            "objectgoal": np.array([self.categories.index(self.goal)]),
            "compass": np.array([(h - h0 + math.pi) % (2 * math.pi) - math.pi], dtype=np.float32),
            "gps": np.array([-zs, xs], dtype=np.float32),
        }
