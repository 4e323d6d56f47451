"""An OVExp ObjectNav agent for habitat-lab, written with ovexp from Python.

The loop habitat-lab users write, with OVExp's parts in the middle:

    RGB-D + pose ──► ovexp.VisionMap (Eq. 2: your dense pixel features, back-projected)
                 ──► ovexp.Predictor.predict (where the goal probably is, Eq. 5)
                 ──► ovexp.select_long_term_goal (Eq. 6) ──► a point goal ──► actions

With habitat-lab (habitat-sim installed; not runnable in this repository's CI):

    import habitat
    from habitat_agent import OVExpAgent
    env = habitat.Env(habitat.get_config("benchmark/nav/objectnav/objectnav_hm3d.yaml"))
    agent = OVExpAgent("checkpoints/cpu/epoch-012.safetensors", feature_fn=my_lseg_features,
                       camera=dict(width=640, height=480, hfov_degrees=79, camera_height=0.88,
                                   min_depth=0.5, max_depth=5.0))
    obs = env.reset()
    agent.reset(env.current_episode.object_category, env.sim.get_agent_state())
    while not env.episode_over:
        obs = env.step(agent.act(obs, env.sim.get_agent_state()))
    print(env.get_metrics())

What habitat-lab must give (ObjectNav HM3D defaults): `observations["depth"]` (H, W, 1) in
metres (`normalize_depth: False`, else multiply by max_depth), the agent state
(`position` [x, y, z], `rotation` quaternion), actions 0 stop, 1 move_forward, 2 turn_left,
3 turn_right. `feature_fn(observations)` returns (h, w, C) pixel features in the checkpoint's
embedding space (the paper: LSeg / dense CLIP features of the RGB frame; a checkpoint trained on
MiniLM text embeddings needs features in MiniLM space). `detect_fn(observations)` says whether
the goal is in view and near (the stop decision); by default it reads a `semantic_category`
observation, as the stub environment gives.

Run here against the stub environment (our simulator's frames; features = the table embedding
of each pixel's category, an ideal segmenter):

    python python/examples/habitat_agent.py --steps 60 [--checkpoint CKPT] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from typing import Any, Callable, Dict, Optional

import numpy as np

import ovexp
import ovexp.testing

STOP, FORWARD, LEFT, RIGHT = 0, 1, 2, 3


class OVExpAgent:
    """OVExp's long-term goals (Eq. 6 on the predictor's map), walked to with the toolkit's
    navigator; stops when `detect_fn` sees the goal."""

    def __init__(self, checkpoint: str, feature_fn: Optional[Callable[[Dict[str, Any]], np.ndarray]] = None, detect_fn: Optional[Callable[[Dict[str, Any], str], bool]] = None,
                 camera: Optional[Dict[str, Any]] = None, map_size: int = 960, cell: float = 0.05, goal_every: int = 10, lam: float = 5.0):
        self.predictor = ovexp.Predictor(checkpoint)
        self.feature_fn = feature_fn or self.label_features
        self.detect_fn = detect_fn or detect_by_labels
        self.camera, self.map_size, self.cell = camera, map_size, cell
        self.goal_every, self.lam = goal_every, lam
        self.categories = None  # label names of a `semantic_category` observation (stub)

    def reset(self, goal: str, agent_state: Any) -> None:
        (x, z, _), _ = ovexp.pose_from_habitat(agent_state.position, agent_state.rotation)
        self.goal = goal
        self.goal_vector = self.predictor.goal_embedding(goal)
        self.map = ovexp.VisionMap(self.map_size, self.cell, camera=self.camera, encoder=self.predictor.encoder, center=(x, z))
        self.steps, self.target, self.target_cell, self.long_term_goals = 0, None, None, []
        self.nav = ovexp.Navigator()
        self.last_pose, self.last_action = None, None

    def label_features(self, observations: Dict[str, Any]) -> np.ndarray:
        """Stand-in for LSeg: each pixel's feature is the checkpoint table's embedding of its
        category (`other` where there is none)."""
        table = self.predictor.class_table()  # (N + 1, C): categories, then other
        index = {n: i for i, n in enumerate(self.predictor.categories)}
        lut = np.array([index.get(n, len(index)) for n in self.categories] + [len(index)])
        cat = observations["semantic_category"].astype(int)
        return table[lut[np.where(cat >= 0, cat, len(self.categories))]]

    def act(self, observations: Dict[str, Any], agent_state: Any) -> int:
        pose, feet = ovexp.pose_from_habitat(agent_state.position, agent_state.rotation)
        self.map.update(self.feature_fn(observations), observations["depth"], pose, feet=feet)
        if self.detect_fn(observations, self.goal):
            return STOP
        agent_cell = self.map.cell_of(pose[0], pose[1])
        if agent_cell is None:
            return STOP
        if self.steps % self.goal_every == 0 or self.target is None:
            prob = self.predictor.predict(self.map, self.goal_vector, center=agent_cell)
            goal = ovexp.select_long_term_goal(prob, self.map.obstacle, self.map.explored, agent_cell, lam=self.lam, cell=self.cell)
            if goal is not None:
                self.target, self.target_cell = self.map.world_of(*goal), goal
                self.long_term_goals.append(goal)
        self.steps += 1
        return self.steer(pose)

    def steer(self, pose) -> int:
        """The toolkit's navigator towards the point goal; a forward move that left the agent
        where it was is recorded as a collision."""
        if self.last_pose is not None and self.last_action == FORWARD and math.dist(self.last_pose[:2], pose[:2]) < 0.01:
            self.nav.collided(self.map, self.last_pose)
        self.last_pose = pose
        action = self.nav.act(self.map, pose, self.target_cell) if self.target_cell is not None else None
        if action is None:  # no goal, or unreachable: look around, and plan anew
            self.target, self.target_cell = None, None
            self.last_action = LEFT
            return LEFT
        self.last_action = {"move_forward": FORWARD, "turn_left": LEFT, "turn_right": RIGHT}[action]
        return self.last_action


def detect_by_labels(observations: Dict[str, Any], goal: str, near: float = 1.0, pixels: int = 20) -> bool:
    """The goal is found when at least `pixels` pixels of its category lie within `near` m."""
    cats = observations.get("semantic_category")
    if cats is None or not hasattr(detect_by_labels, "categories"):
        return False
    k = detect_by_labels.categories.index(goal)
    depth = observations["depth"][:, :, 0]
    return int(((cats == k) & (depth > 0) & (depth < near)).sum()) >= pixels


def run_stub(checkpoint: Optional[str], scene: Optional[str], steps: int, seed: int) -> Dict[str, Any]:
    tmp = tempfile.mkdtemp(prefix="ovexp-agent-")
    scene = scene or ovexp.testing.synth_house(tmp, seed=1, index=0)
    env = ovexp.testing.StubHabitatEnv(scene, seed=seed, max_steps=steps)
    if checkpoint is None:
        print("no --checkpoint: using an untrained random one (the loop runs; its goals mean nothing)", file=sys.stderr)
        checkpoint = ovexp.testing.random_checkpoint(tmp + "/ckpt", model=dict(embed_dim=32, patch=16, patch_dim=64, hidden=32, heads=4, feed_forward=64, crop=240, input_stride=2),
                                                     categories=env.categories)
    agent = OVExpAgent(checkpoint, camera=env.camera)
    agent.categories = detect_by_labels.categories = env.categories
    obs = env.reset()
    agent.reset(env.current_episode.object_category, env.sim.get_agent_state())
    while not env.episode_over:
        obs = env.step(agent.act(obs, env.sim.get_agent_state()))
    m = env.get_metrics()
    return {"goal": env.goal, **m, "explored_cells": int((agent.map.explored > 0).sum()), "long_term_goals": len(agent.long_term_goals)}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--checkpoint", help="an ovexp-train checkpoint (default: an untrained random one)")
    ap.add_argument("--scene", help="an HM3DSem-style scene folder (default: a procedural house)")
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true", help="print the summary as JSON")
    a = ap.parse_args(argv)
    r = run_stub(a.checkpoint, a.scene, a.steps, a.seed)
    print(json.dumps(r) if a.json else "  ".join(f"{k} {v}" for k, v in r.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())
