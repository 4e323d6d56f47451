"""An OVExp ObjectNav agent for habitat-lab, written with ovexp from Python.

The loop habitat-lab users write, with OVExp's parts in the middle:

    depth + gps/compass ──► ovexp.VisionMap (Eq. 2: your dense pixel features, back-projected)
                        ──► ovexp.Predictor.predict (where the goal probably is, Eq. 5)
                        ──► ovexp.select_long_term_goal (Eq. 6) ──► a point goal
                        ──► ovexp.Navigator ──► actions

`OVExpAgent` has habitat-lab's `Agent` interface (`reset()`, `act(observations)` → `{"action":
int}`) and reads only the ObjectNav sensors (depth, gps, compass, objectgoal) plus what you give
it, so it runs under `habitat.Benchmark` (habitat-sim installed; not runnable in this
repository's CI):

    import habitat
    from habitat_agent import OVExpAgent
    config = habitat.get_config("benchmark/nav/objectnav/objectnav_hm3d.yaml")
    agent = OVExpAgent("checkpoints/cpu/epoch-012.safetensors",
                       goal_names=["chair", "bed", "plant", "toilet", "tv_monitor", "sofa"],
                       feature_fn=my_lseg_features, detect_fn=my_detector,
                       camera=dict(width=640, height=480, hfov_degrees=79, camera_height=0.88,
                                   min_depth=0.5, max_depth=5.0))
    print(habitat.Benchmark(config).evaluate(agent))

What it expects (ObjectNav HM3D defaults): `depth` (H, W, 1), normalised to [0, 1] unless
`normalized_depth=False` (`ovexp.depth_from_habitat` undoes habitat's clipping and scaling);
`gps` [forward, right] and `compass` [heading] relative to the episode start (the map is
centred on the start, in the start's frame); `objectgoal` [index into `goal_names`]; actions 0
stop, 1 move_forward, 2 turn_left, 3 turn_right. `feature_fn(observations)` returns (h, w, C)
pixel features in the checkpoint's embedding space (the paper: LSeg / dense CLIP features of the
RGB frame; a checkpoint trained on MiniLM text embeddings needs features in MiniLM space).
`detect_fn(observations, goal)` says whether the goal is in view and near (the stop decision).
Both default to reading a `semantic_category` observation with `label_names`, as the stub
environment gives; without one they raise, naming what to pass.

Run here against the stub environment (our simulator's frames; features = the table embedding
of each pixel's category, an ideal segmenter):

    python python/examples/habitat_agent.py --steps 300 [--checkpoint CKPT] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from typing import Any, Callable, Dict, Optional, Sequence

import numpy as np

import ovexp
import ovexp.testing

STOP, FORWARD, LEFT, RIGHT = 0, 1, 2, 3


class OVExpAgent:
    """OVExp's long-term goals (Eq. 6 on the predictor's map), walked to with the toolkit's
    navigator; stops when `detect_fn` sees the goal."""

    def __init__(self, checkpoint: str, goal_names: Sequence[str], feature_fn: Optional[Callable[[Dict[str, Any]], np.ndarray]] = None,
                 detect_fn: Optional[Callable[[Dict[str, Any], str], bool]] = None, label_names: Optional[Sequence[str]] = None,
                 camera: Optional[Dict[str, Any]] = None, normalized_depth: bool = True, map_size: int = 960, cell: float = 0.05,
                 goal_every: int = 10, lam: float = 5.0, max_height: float = 2.2):
        self.predictor = ovexp.Predictor(checkpoint)
        self.goal_names = list(goal_names)
        self.label_names = list(label_names) if label_names is not None else None
        self.feature_fn = feature_fn or self.label_features
        self.detect_fn = detect_fn or self.detect_by_labels
        self.camera = dict(camera or {})
        self.normalized_depth = normalized_depth
        self.map_size, self.cell, self.goal_every, self.lam, self.max_height = map_size, cell, goal_every, lam, max_height
        self.reset()

    def reset(self) -> None:
        """A new episode: an empty map centred on the start (gps origin)."""
        self.map = ovexp.VisionMap(self.map_size, self.cell, camera=self.camera or None, encoder=self.predictor.encoder)
        self.nav = ovexp.Navigator()
        self.goal, self.goal_vector = None, None
        self.steps, self.target, self.long_term_goals = 0, None, []
        self.planned_at = -10**9
        self.last_pose, self.last_action = None, None

    def _labels(self, observations: Dict[str, Any], what: str) -> np.ndarray:
        if "semantic_category" not in observations or self.label_names is None:
            raise ValueError(f"OVExpAgent: pass {what} (no `semantic_category` observation with label_names to fall back on)")
        return observations["semantic_category"].astype(int)

    def label_features(self, observations: Dict[str, Any]) -> np.ndarray:
        """Stand-in for LSeg: each pixel's feature is the checkpoint table's embedding of its
        category (`other` where there is none)."""
        cat = self._labels(observations, "feature_fn=… (dense pixel features in the checkpoint's embedding space)")
        table = self.predictor.class_table()  # (N + 1, C): categories, then other
        index = {n: i for i, n in enumerate(self.predictor.categories)}
        lut = np.array([index.get(n, len(index)) for n in self.label_names] + [len(index)])
        return table[lut[np.where(cat >= 0, cat, len(self.label_names))]]

    def detect_by_labels(self, observations: Dict[str, Any], goal: str, near: float = 1.0, pixels: int = 20) -> bool:
        """The goal is found when at least `pixels` pixels of its category lie within `near` m."""
        cat = self._labels(observations, "detect_fn=… (is the goal in view and within reach?)")
        depth = ovexp.depth_from_habitat(observations["depth"], self.map.camera["min_depth"], self.map.camera["max_depth"], self.normalized_depth)
        return int(((cat == self.label_names.index(goal)) & (depth > 0) & (depth < near)).sum()) >= pixels

    def act(self, observations: Dict[str, Any]) -> Dict[str, int]:
        if self.goal is None:
            self.goal = self.goal_names[int(observations["objectgoal"][0])]
            self.goal_vector = self.predictor.goal_embedding(self.goal)
        # the start's frame: forward = −z, right = +x, heading counter-clockwise from the start's
        forward, right = (float(v) for v in observations["gps"][:2])
        pose = (right, -forward, float(observations["compass"][0]))
        cam = self.map.camera
        depth = ovexp.depth_from_habitat(observations["depth"], cam["min_depth"], cam["max_depth"], self.normalized_depth)
        self.map.update(self.feature_fn(observations), depth, pose, feet=0.0, band=(-1.0, self.max_height))
        if self.detect_fn(observations, self.goal):
            return {"action": STOP}
        agent_cell = self.map.cell_of(pose[0], pose[1])
        if agent_cell is None:
            return {"action": STOP}
        # a new long-term goal every `goal_every` steps (PEANUT's update_goal_freq), sooner when
        # the last one was reached or unreachable, but not more often than every 3 steps: a
        # query on a dense vision map costs ~0.7 s at the paper's width on 2 CPU cores
        since = self.steps - self.planned_at
        if since >= self.goal_every or (self.target is None and since >= 3):
            self.planned_at = self.steps
            prob = self.predictor.predict(self.map, self.goal_vector, center=agent_cell)
            goal = ovexp.select_long_term_goal(prob, self.map.obstacle, self.map.explored, agent_cell, lam=self.lam, cell=self.cell)
            self.target = goal
            if goal is not None:
                self.long_term_goals.append(goal)
        self.steps += 1
        return {"action": self.steer(pose)}

    def steer(self, pose) -> int:
        """The toolkit's navigator towards the point goal; a forward move that left the agent
        where it was is recorded as a collision."""
        if self.last_pose is not None and self.last_action == FORWARD and math.dist(self.last_pose[:2], pose[:2]) < 0.01:
            self.nav.collided(self.map, self.last_pose)
        self.last_pose = pose
        action = self.nav.act(self.map, pose, self.target) if self.target is not None else None
        if action is None:  # no goal, or unreachable: look around, and plan anew
            self.target = None
            self.last_action = LEFT
            return LEFT
        self.last_action = {"move_forward": FORWARD, "turn_left": LEFT, "turn_right": RIGHT}[action]
        return self.last_action


def run_stub(checkpoint: Optional[str], scene: Optional[str], steps: int, seed: int) -> Dict[str, Any]:
    tmp = tempfile.mkdtemp(prefix="ovexp-agent-")
    scene = scene or ovexp.testing.synth_house(tmp, seed=1, index=0)
    env = ovexp.testing.StubHabitatEnv(scene, seed=seed, max_steps=steps)
    if checkpoint is None:
        print("no --checkpoint: using an untrained random one (the loop runs; its goals mean nothing)", file=sys.stderr)
        checkpoint = ovexp.testing.random_checkpoint(tmp + "/ckpt", model=dict(embed_dim=32, patch=16, patch_dim=64, hidden=32, heads=4, feed_forward=64, crop=240, input_stride=2),
                                                     categories=env.categories)
    agent = OVExpAgent(checkpoint, goal_names=env.categories, label_names=env.categories, camera=env.camera, normalized_depth=env.normalize_depth)
    obs = env.reset()
    agent.reset()
    while not env.episode_over:
        obs = env.step(agent.act(obs))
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
