"""ovexp from Python: read ovexp datasets, build the paper's maps, predict where a goal object is
and choose long-term goals — the Rust toolkit's own code (PyO3), so Python and the CLI agree.

    import ovexp
    ds = ovexp.Dataset("datasets/synth/maps")           # ovexp-data generate's output
    s = ds.sample(0)                                     # dict of numpy arrays
    p = ovexp.Predictor("checkpoints/demo/epoch-002.safetensors")
    prob = p.predict(s, "chair")                         # (M, M) probabilities, Eq. 5
    goal = ovexp.select_long_term_goal(prob, s["obstacle"], s["explored"], s["agent_cell"])  # Eq. 6

Every map is in the toolkit's frame: row = +z, column = +x, 5 cm cells, centred on the
episode start (docs/FORMATS.md). Errors are Python exceptions naming the file and the problem:
FileNotFoundError / OSError (I/O), ValueError (malformed files, bad arguments), RuntimeError.
`ovexp.torch` holds the PyTorch module for fine-tuning (needs torch); `ovexp.testing` fixtures
and a stub Habitat environment.
"""

from __future__ import annotations

import json
import math
import os
from typing import Any, Dict, Iterator, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _ovexp

__all__ = [
    "Dataset",
    "EmbeddingTable",
    "language_map",
    "VisionMap",
    "Predictor",
    "select_long_term_goal",
    "Navigator",
    "read_safetensors",
    "pose_from_habitat",
    "depth_from_habitat",
    "__version__",
]

__version__ = _ovexp.version()

Cell = Union[int, Tuple[int, int]]


def _cell_index(cell: Cell, size: int, what: str = "cell") -> int:
    """A map cell as `row * size + col` from an index or a `(row, col)` pair."""
    if cell is None:
        raise ValueError(f"{what} is None (the agent is off the map?): give a (row, col) cell")
    if isinstance(cell, np.ndarray) and cell.ndim == 0:
        cell = int(cell)
    if isinstance(cell, (tuple, list, np.ndarray)) and len(cell) == 2:
        r, c = int(cell[0]), int(cell[1])
        if not (0 <= r < size and 0 <= c < size):
            raise ValueError(f"{what} {tuple(cell)} lies outside the {size}×{size} map")
        return r * size + c
    i = int(cell)
    if not 0 <= i < size * size:
        raise ValueError(f"{what} {i} lies outside the {size}×{size} map")
    return i


def _u8_plane(a: Any, what: str) -> np.ndarray:
    """An (M, M) plane as uint8 confidences ×255 (bool → 0/255, float in [0, 1] → ×255)."""
    a = np.asarray(a)
    if a.ndim != 2:
        raise ValueError(f"{what} must be a 2-D (M, M) array, got shape {a.shape}")
    return np.ascontiguousarray(_u8_stack(a))


def _f32(a: Any, ndim: int, what: str) -> np.ndarray:
    a = np.ascontiguousarray(np.asarray(a, dtype=np.float32))
    if a.ndim != ndim:
        raise ValueError(f"{what} must be {ndim}-D, got shape {a.shape}")
    return a


def _coo(semantic: Any) -> Tuple[np.ndarray, np.ndarray, np.ndarray, Optional[int]]:
    """Categories as COO (cells u32, categories u16, values u8) and N if known, from a dense
    (N, M, M) array or a (cells, categories, values) triple."""
    if isinstance(semantic, tuple) and len(semantic) == 3:
        cells, cats, vals = (np.asarray(a) for a in semantic)
        for a, name, top in [(cells, "cells", 2**32 - 1), (cats, "categories", 2**16 - 1), (vals, "values", 255)]:
            if a.ndim != 1 or (a.size and (a.min() < 0 or a.max() > top)):
                raise ValueError(f"semantic COO {name} must be a 1-D array of integers in [0, {top}]")
        return (
            np.ascontiguousarray(cells, dtype=np.uint32),
            np.ascontiguousarray(cats, dtype=np.uint16),
            np.ascontiguousarray(vals, dtype=np.uint8),
            None,
        )
    sem = np.asarray(semantic)
    if sem.ndim != 3 or sem.shape[1] != sem.shape[2]:
        raise ValueError(f"semantic must be (N, M, M) or a (cells, categories, values) triple, got shape {sem.shape}")
    sem = np.ascontiguousarray(_u8_stack(sem))
    cells, cats, vals = _ovexp.coo_from_dense(sem)
    return cells, cats, vals, sem.shape[0]


def _same_grid(semantic: Any, obstacle: np.ndarray) -> None:
    if not (isinstance(semantic, tuple) and len(semantic) == 3):
        shape = np.shape(semantic)
        if len(shape) == 3 and shape[1:] != obstacle.shape:
            raise ValueError(f"semantic is {shape} but obstacle is {obstacle.shape}: the category planes must be (N, M, M) on the same grid")


def _u8_stack(sem: np.ndarray) -> np.ndarray:
    """Confidences as uint8 ×255: bool → 0/255, float in [0, 1] → ×255, integers clipped."""
    if sem.dtype == np.bool_:
        return sem.astype(np.uint8) * 255
    if np.issubdtype(sem.dtype, np.floating):
        return np.clip(np.rint(sem * 255.0), 0, 255).astype(np.uint8)
    if sem.dtype == np.uint8:
        return sem
    return np.clip(sem, 0, 255).astype(np.uint8)


# ---------------------------------------------------------------------------------------------
# Datasets


class Dataset:
    """A dataset folder written by `ovexp-data generate` (`manifest.json` + `shards/`).

    `len(ds)` counts input samples (snapshots 25…250 of every episode), of one split when
    `split` is given ("train" / "val"). `ds.sample(i)` decodes one; iteration yields every
    sample in manifest order (each episode's record is decoded once for its samples).
    Records are checked (CRC32) as they are read; `verify()` checks the whole folder.
    """

    def __init__(self, path: Union[str, os.PathLike], split: Optional[str] = None):
        self._ds = _ovexp.Dataset(os.fspath(path))
        splits = set(self._ds.scene_splits().values())
        if split is not None and split not in splits:
            raise ValueError(f"{os.fspath(path)}: no scene of split {split!r} (splits: {sorted(splits)})")
        self.split = split
        self._samples: List[Tuple[int, int]] = self._ds.samples(split)
        self._config: Dict[str, Any] = json.loads(self._ds.config_json())
        self._episodes: Optional[List[Dict[str, Any]]] = None

    @property
    def path(self) -> str:
        return self._ds.path

    @property
    def categories(self) -> List[str]:
        """Category names in channel order (`semantic[i]` is `categories[i]`)."""
        return self._ds.categories

    @property
    def other(self) -> str:
        """The background class name of Eq. 1 (explored cells with no category)."""
        return self._ds.other

    @property
    def config(self) -> Dict[str, Any]:
        """The generation config the maps were made with (`manifest.json` `config`)."""
        return self._config

    @property
    def map_size(self) -> int:
        return int(self._config["map"]["size"])

    @property
    def cell(self) -> float:
        return float(self._config["map"]["cell"])

    @property
    def splits(self) -> List[str]:
        return sorted(set(self._ds.scene_splits().values()))

    @property
    def episodes(self) -> List[Dict[str, Any]]:
        """Every episode record: index, scene, split, episode, storey, floor_height, start
        (x, z, heading), steps (snapshot steps, the last is the final map), coverage (floor
        coverage at the end), samples (input snapshots)."""
        if self._episodes is None:
            self._episodes = self._ds.episodes()
        return self._episodes

    def __len__(self) -> int:
        return len(self._samples)

    def sample(self, i: int, sparse: bool = False) -> Dict[str, Any]:
        """Sample `i` (negative counts from the end) as a dict:

        - `obstacle`, `explored`: (M, M) uint8 confidences ×255;
        - `semantic`: (N, M, M) uint8, or with `sparse=True` a COO triple
          `(cells uint32, categories uint16, values uint8)`, `cell = row * M + col`;
        - `ground_truth`: the full-storey categories, the same form (the training targets);
        - `trajectory`: (T, 3) float32 `x, z, heading` after every step (index 0 = start);
        - `agent_cell`: `(row, col)` of the agent when the snapshot was taken (or None);
        - `step`, `scene`, `split`, `episode`, `snapshot`, `storey`, `map_center` (world x, z),
          `cell` (m), `categories` (names), `other`, `sparse`.
        """
        n = len(self._samples)
        if not -n <= i < n:
            raise IndexError(f"sample {i} out of range ({n} samples{' in split ' + self.split if self.split else ''})")
        episode, snapshot = self._samples[i]
        d = self._ds.sample(episode, snapshot, sparse)
        d["categories"] = self.categories
        d["other"] = self.other
        return d

    __getitem__ = sample

    def __iter__(self) -> Iterator[Dict[str, Any]]:
        for i in range(len(self)):
            yield self.sample(i)

    def iter(self, sparse: bool = False) -> Iterator[Dict[str, Any]]:
        """Every sample in order, dense or sparse."""
        for i in range(len(self)):
            yield self.sample(i, sparse=sparse)

    def verify(self) -> int:
        """Checks checksums, the manifest and every record; returns the number of records.
        Raises ValueError naming the first bad file."""
        return self._ds.verify()

    def __repr__(self) -> str:
        return f"ovexp.Dataset({self.path!r}, split={self.split!r}, samples={len(self)})"


# ---------------------------------------------------------------------------------------------
# Embedding tables, Eq. 1


class EmbeddingTable:
    """An embedding table (`ovexp-data embed`, or a checkpoint's `train.data.table`): names →
    text embeddings, with the encoder that made them."""

    def __init__(self, path: Union[str, os.PathLike]):
        self._t = _ovexp.EmbeddingTable(os.fspath(path))

    names = property(lambda self: self._t.names)
    dim = property(lambda self: self._t.dim)
    encoder = property(lambda self: self._t.encoder)
    prompt = property(lambda self: self._t.prompt)
    normalized = property(lambda self: self._t.normalized)

    def __getitem__(self, name: str) -> np.ndarray:
        """The (C,) float32 embedding of `name` (KeyError if absent)."""
        return self._t.get(name)

    def __contains__(self, name: str) -> bool:
        return name in self._t

    def __len__(self) -> int:
        return len(self._t)

    def class_table(self, categories: Sequence[str], other: str = "other") -> np.ndarray:
        """(K + 1, C) float32: the rows of `categories` in order, then `other`'s."""
        return self._t.class_table(list(categories), other)

    def __repr__(self) -> str:
        return f"ovexp.EmbeddingTable({len(self)} names, {self.dim}-d, encoder {self.encoder!r})"


def language_map(sample: Dict[str, Any], table: Union[EmbeddingTable, np.ndarray], categories: Optional[Sequence[str]] = None, other: Optional[str] = None) -> np.ndarray:
    """The language map of Eq. 1, `(C + 2, M, M)` float32: obstacle, explored (confidences in
    [0, 1]), then per cell `Σ_i M_i f_i / Σ_i M_i` over its categories, `f_other` on explored
    cells with none, 0 on unexplored cells.

    `sample`: a `Dataset.sample` dict (dense or sparse) or any dict with `obstacle`,
    `explored` and `semantic`. `table`: an EmbeddingTable (rows looked up by the sample's
    `categories` names and `other`), or a `(N + 1, C)` class table already in channel order.
    """
    obstacle = _u8_plane(sample["obstacle"], "obstacle")
    explored = _u8_plane(sample["explored"], "explored")
    _same_grid(sample["semantic"], obstacle)
    cells, cats, vals, n = _coo(sample["semantic"])
    if isinstance(table, EmbeddingTable):
        names = list(categories if categories is not None else sample.get("categories") or [])
        if not names:
            raise ValueError("language_map: pass categories= (the map's category names in channel order) or a sample that has them")
        class_table = table.class_table(names, other or sample.get("other") or "other")
    else:
        class_table = _f32(table, 2, "the class table")
    num = n if n is not None else class_table.shape[0] - 1
    return _ovexp.language_map_coo(obstacle, explored, (cells, cats, vals), num, class_table)


# ---------------------------------------------------------------------------------------------
# Eq. 2


def pose_from_habitat(position: Sequence[float], rotation: Any) -> Tuple[Tuple[float, float, float], float]:
    """`((x, z, heading), feet)` from a Habitat agent state (`sim.get_agent_state()`):
    `position` `[x, y, z]` (y = the agent's feet) and `rotation` a quaternion — an object with
    `.w`, `.y` (numpy-quaternion, Magnum) or a sequence `[x, y, z, w]`
    (`habitat_sim.utils.common.quat_to_coeffs`), or a Magnum quaternion (`.scalar`,
    `.vector`). Habitat's agent faces −z at identity and a
    yaw turns it about +y, which is the toolkit's heading (0 = facing −z, counter-clockwise seen
    from above): heading = 2·atan2(q_y, q_w)."""
    if hasattr(rotation, "w") and hasattr(rotation, "y"):
        qw, qy = float(rotation.w), float(rotation.y)
    elif hasattr(rotation, "scalar") and hasattr(rotation, "vector"):
        qw, qy = float(rotation.scalar), float(rotation.vector[1])
    else:
        q = list(rotation)
        if len(q) != 4:
            raise ValueError(f"rotation must be a quaternion ([x, y, z, w] or an object with .w, .y), got {rotation!r}")
        qy, qw = float(q[1]), float(q[3])
    heading = 2.0 * math.atan2(qy, qw)
    heading = (heading + math.pi) % (2 * math.pi) - math.pi
    return (float(position[0]), float(position[2]), heading), float(position[1])


def depth_from_habitat(depth: Any, min_depth: float = 0.5, max_depth: float = 5.0, normalized: bool = True) -> np.ndarray:
    """Habitat's depth observation as `VisionMap.update` reads it: (H, W) float32 metres with 0
    where Habitat has no measurement. habitat-lab's depth sensor clips to
    `[min_depth, max_depth]` and, with `normalize_depth: True` (its default), maps that range
    to [0, 1]; a pixel at either end is a clipped value (nothing within range, or too close),
    not a surface, and is dropped (SemExp's preprocessing drops the far end too)."""
    d = np.asarray(depth, dtype=np.float32)
    if d.ndim == 3 and d.shape[2] == 1:
        d = d[:, :, 0]
    if d.ndim != 2:
        raise ValueError(f"depth must be (H, W) or (H, W, 1), got shape {d.shape}")
    if normalized:
        d = min_depth + d * (max_depth - min_depth)
    eps = 1e-3 * (max_depth - min_depth)
    return np.where((d > min_depth + eps) & (d < max_depth - eps), d, 0.0).astype(np.float32)


class VisionMap:
    """The paper's Eq. 2 map from RGB-D frames: each depth pixel is back-projected through the
    toolkit's pinhole (the camera of `camera`: width, height, hfov_degrees, camera_height,
    min_depth, max_depth; default 160×120, 79°, 0.88 m, 0.5–5 m) and binned into 5 cm cells as
    the categorical mapper bins its hits; points above the floor add their pixel's feature to
    the cell's running mean `M_t = (M_{t-1} N_{t-1} + m_t) / (N_{t-1} + 1)`. Obstacle and
    explored are made as in the categorical maps.

    `update(features, depth, pose)`: `features` (h, w, C) float32 dense pixel features (e.g.
    LSeg's or a dense CLIP's, any h × w: depth pixel (v, u) reads feature pixel
    (v·h/H, u·w/W)); `depth` (H, W) or (H, W, 1) z-depth in metres, 0 or out of
    `[min_depth, max_depth]` = no point (pass Habitat's through `depth_from_habitat`, which
    un-normalises it and drops its clipped pixels); `pose` `(x, z, heading)` in
    the Habitat world frame (see `pose_from_habitat`); `feet` the floor height under the agent
    (world y); `band` `(bottom, top)` heights of the storey (default: all).

    The map is centred on `center` (world x, z; default the origin — pass the episode start).
    """

    def __init__(self, size: int = 960, cell: float = 0.05, camera: Optional[Dict[str, Any]] = None, dim: Optional[int] = None, encoder: str = "unknown", center: Tuple[float, float] = (0.0, 0.0), map_config: Optional[Dict[str, Any]] = None):
        if int(size) <= 0 or not (math.isfinite(float(cell)) and float(cell) > 0):
            raise ValueError(f"VisionMap needs size > 0 and a finite cell > 0 (got size {size}, cell {cell})")
        self._args = dict(size=int(size), cell=float(cell), encoder=str(encoder), center_x=float(center[0]), center_z=float(center[1]),
                          camera_json=json.dumps(_camera(camera)), map_json=json.dumps(map_config) if map_config else None)
        self._vm = None
        if dim is not None:
            self._make(int(dim))

    def _make(self, dim: int) -> None:
        a = self._args
        self._vm = _ovexp.VisionMap(a["size"], a["cell"], dim, a["encoder"], a["center_x"], a["center_z"], a["camera_json"], a["map_json"])

    def _native(self):
        if self._vm is None:
            raise ValueError("the VisionMap is empty: call update() first or give dim=")
        return self._vm

    def update(self, features: Any, depth: Any, pose: Sequence[float], feet: float = 0.0, band: Optional[Tuple[float, Optional[float]]] = None) -> int:
        """Adds one frame; returns the number of points that added a feature."""
        f = _f32(features, 3, "features (h, w, C)")
        d = np.asarray(depth, dtype=np.float32)
        if d.ndim == 3 and d.shape[2] == 1:
            d = d[:, :, 0]
        d = _f32(d, 2, "depth (H, W)")
        if self._vm is None:
            if f.shape[2] == 0:
                raise ValueError("features have 0 channels")
            self._make(f.shape[2])
        elif f.shape[2] != self._vm.dim:
            raise ValueError(f"features have {f.shape[2]} channels but this map holds {self._vm.dim}-d features")
        x, z, heading = (float(v) for v in pose)
        bottom, top = (None, None) if band is None else band
        return self._vm.update(f, d, x, z, heading, float(feet), bottom, top)

    size = property(lambda self: self._args["size"])
    cell = property(lambda self: self._args["cell"])
    encoder = property(lambda self: self._args["encoder"])
    center = property(lambda self: (self._args["center_x"], self._args["center_z"]))
    camera = property(lambda self: json.loads(self._args["camera_json"]))
    dim = property(lambda self: None if self._vm is None else self._vm.dim)
    features = property(lambda self: self._native().features, doc="(C, M, M) float32 running means")
    counts = property(lambda self: self._native().counts, doc="(M, M) uint32 points averaged per cell")
    obstacle = property(lambda self: self._native().obstacle, doc="(M, M) float32 in [0, 1]")
    explored = property(lambda self: self._native().explored, doc="(M, M) float32 in [0, 1]")

    def cell_of(self, x: float, z: float) -> Optional[Tuple[int, int]]:
        """`(row, col)` of world point (x, z), or None off the map."""
        m, c = self.size, self.cell
        col = math.floor((x - self.center[0]) / c + m / 2)
        row = math.floor((z - self.center[1]) / c + m / 2)
        return (row, col) if 0 <= row < m and 0 <= col < m else None

    def world_of(self, row: int, col: int) -> Tuple[float, float]:
        """World (x, z) of a cell's centre."""
        m, c = self.size, self.cell
        return self.center[0] + (col - m / 2 + 0.5) * c, self.center[1] + (row - m / 2 + 0.5) * c

    def to_map(self, background: Optional[Any] = None) -> np.ndarray:
        """(C + 2, M, M) float32: obstacle, explored, features. `background` (C,) fills explored
        cells no feature reached (the `other` embedding, as Eq. 1 does)."""
        bg = None if background is None else _f32(background, 1, "background")
        return self._native().to_map(bg)

    def save(self, path: Union[str, os.PathLike]) -> None:
        """Saves as safetensors (`map` [C + 2, M, M], metadata `encoder`)."""
        self._native().save(os.fspath(path))


def _camera(camera: Optional[Dict[str, Any]]) -> Dict[str, Any]:
    base = dict(width=160, height=120, hfov_degrees=79.0, camera_height=0.88, min_depth=0.5, max_depth=5.0)
    if camera:
        unknown = set(camera) - set(base)
        if unknown:
            raise ValueError(f"camera: unknown keys {sorted(unknown)} (known: {sorted(base)})")
        base.update(camera)
    return base


# ---------------------------------------------------------------------------------------------
# The predictor, Eq. 6


class Predictor:
    """A trained checkpoint (`ovexp-train fit`'s `epoch-NNN.safetensors` with its
    `config.json`), run by the Rust model on CPU.

    `predict(map, goal)` → (M, M) float32 goal probabilities σ(P) in the map's frame: the
    model reads the window of `window` cells around `center` (every `input_stride`-th cell),
    cells outside it get 0. `map` is a `Dataset.sample` dict (categorical, the fast path
    `ovexp-eval` runs), a `(C + 2, M, M)` language or vision map, or a `VisionMap`. `goal` is
    a category name (embedded with the checkpoint's table) or a (C,) embedding vector — any
    vector of the encoder's space, e.g. a CLIP image embedding of an InstanceImageNav goal.
    `views` (1, 4 or 8) averages flipped and turned views (test-time augmentation).
    """

    def __init__(self, checkpoint: Union[str, os.PathLike], device: str = "cpu", views: int = 1):
        if device != "cpu":
            raise ValueError(f"device {device!r}: the Python package runs the model on CPU (the toolkit's GPU path is `ovexp-train --device wgpu`); use device='cpu'")
        self._p = _ovexp.Predictor(os.fspath(checkpoint), int(views))
        self.config: Dict[str, Any] = json.loads(self._p.config_json)

    path = property(lambda self: self._p.path)
    categories = property(lambda self: self._p.categories)
    other = property(lambda self: self._p.other)
    window = property(lambda self: self._p.window, doc="side of the map window the model reads (cells)")
    encoder = property(lambda self: self._p.encoder)
    embedding_dim = property(lambda self: int(self.config["embed_dim"]))
    crop = property(lambda self: int(self.config["crop"]))
    input_stride = property(lambda self: int(self.config["input_stride"]))

    def goal_embedding(self, name: str) -> np.ndarray:
        """(C,) float32 embedding of `name` from the checkpoint's table (KeyError if absent)."""
        return self._p.goal_embedding(name)

    def class_table(self) -> np.ndarray:
        """(N + 1, C) float32 class embeddings of the checkpoint's categories, then `other`."""
        return self._p.class_table()

    def _goal(self, goal: Union[str, Any]) -> np.ndarray:
        if isinstance(goal, str):
            return self.goal_embedding(goal)
        g = _f32(goal, 1, "goal")
        if g.shape[0] != self.embedding_dim:
            raise ValueError(f"the goal embedding has {g.shape[0]} values; {self.path} takes {self.embedding_dim}")
        return g

    def predict(self, map: Any, goal: Union[str, Any], center: Optional[Cell] = None) -> np.ndarray:
        """(M, M) probabilities; `center` (row, col) or a cell index, default the sample's
        `agent_cell`, else the map's centre."""
        g = self._goal(goal)
        if isinstance(map, VisionMap):
            map = map.to_map(background=self.goal_embedding(self.other) if self.other in self._p.table_names else None)
        if isinstance(map, dict):
            obstacle = _u8_plane(map["obstacle"], "obstacle")
            m = obstacle.shape[0]
            if center is None:
                center = map.get("agent_cell") or (m // 2, m // 2)
            _same_grid(map["semantic"], obstacle)
            cells, cats, vals, n = _coo(map["semantic"])
            if n is not None and n != len(self.categories):
                raise ValueError(f"the map has {n} categories; {self.path} was trained on {len(self.categories)}")
            return self._p.predict_categorical(obstacle, _u8_plane(map["explored"], "explored"), (cells, cats, vals), _cell_index(center, m, "center"), g)
        x = _f32(map, 3, "map (C + 2, M, M)")
        m = x.shape[1]
        if center is None:
            center = (m // 2, m // 2)
        return self._p.predict_dense(x, _cell_index(center, m, "center"), g)

    def logits(self, x: Any, goal: Union[str, Any]) -> np.ndarray:
        """Raw logits (S, S) for one model input `x` (C + 2, S, S) with S = the crop — no window,
        stride or views. For parity checks."""
        return self._p.logits(_f32(x, 3, "x (C + 2, S, S)"), self._goal(goal))

    def __repr__(self) -> str:
        return f"ovexp.Predictor({self.path!r}, window={self.window}, {self.embedding_dim}-d goals)"


def select_long_term_goal(prob: Any, obstacle: Any, explored: Any, agent_cell: Cell, lam: float = 5.0, cell: float = 0.05, exclude_radius: float = 0.75) -> Optional[Tuple[int, int]]:
    """Eq. 6 as `ovexp-eval` plans it: on the planning grid (4 × 4 map cells, obstacles
    dilated by the agent's clearance, passable only within the explored part's bounding box
    plus 3 planning cells — beyond it the map knows nothing; the agent's cell freed and cells
    within `exclude_radius` m of it, PEANUT's goal-reached distance, excluded), the unexplored
    cell reachable from the agent that
    maximises `σ(P) · exp(−d / λ)` (d the geodesic distance in metres, λ = `lam`, PEANUT's 5 m).
    Returns the map cell `(row, col)` at the chosen planning cell's centre, or None when nothing
    unexplored is reachable. `prob` (M, M) probabilities; `obstacle`, `explored` (M, M) uint8
    confidences ×255, bool, or float in [0, 1]; `agent_cell` (row, col) or an index.

    Stateless: `ovexp-eval`'s explorer also keeps, over an episode, the cells the agent walked
    (marked explored: a level camera never sees the floor at its feet), its collision marks,
    the goals it gave up, a new goal on arrival, and a tighter clearance when walled in; a caller
    who wants those keeps them (mark visited cells explored before calling)."""
    p = _f32(prob, 2, "prob")
    o = _u8_plane(obstacle, "obstacle")
    e = _u8_plane(explored, "explored")
    if p.shape[0] != p.shape[1] or o.shape != p.shape or e.shape != p.shape:
        raise ValueError(f"prob, obstacle and explored must all be (M, M); got {p.shape}, {o.shape}, {e.shape}")
    m = p.shape[0]
    g = _ovexp.select_long_term_goal(p, o, e, _cell_index(agent_cell, m, "agent_cell"), float(lam), float(cell), float(exclude_radius))
    return None if g is None else (g // m, g % m)


class Navigator:
    """The toolkit's local navigator, as `ovexp-eval`'s agent walks to its long-term goals: a
    geodesic distance field over the planning grid of the agent's own map, followed downhill
    and steered with the discrete actions (0.25 m forward, 30° turns); a blocked forward move
    (`collided()`) becomes an obstacle. Keep one per episode.

    `act(map, pose, goal_cell)` → "move_forward" / "turn_left" / "turn_right", or None when the
    goal cell cannot be reached on the map. `map` is a VisionMap or a dict with `obstacle`,
    `explored`, `map_center` (world x, z) and `cell` (a Dataset sample has them)."""

    def __init__(self):
        self._n = _ovexp.Navigator()

    @staticmethod
    def _planes(map):
        if isinstance(map, VisionMap):
            return _u8_plane(map.obstacle, "obstacle"), _u8_plane(map.explored, "explored"), map.cell, map.center
        return _u8_plane(map["obstacle"], "obstacle"), _u8_plane(map["explored"], "explored"), float(map.get("cell", 0.05)), tuple(map.get("map_center", (0.0, 0.0)))

    def act(self, map: Any, pose: Sequence[float], goal_cell: Cell) -> Optional[str]:
        o, e, cell, (cx, cz) = self._planes(map)
        x, z, h = (float(v) for v in pose)
        return self._n.act(o, e, cell, cx, cz, x, z, h, _cell_index(goal_cell, o.shape[0], "goal_cell"))

    def collided(self, map: Any, pose: Sequence[float]) -> None:
        """The last move_forward from `pose` did not move the agent."""
        o, e, cell, (cx, cz) = self._planes(map)
        x, z, h = (float(v) for v in pose)
        self._n.collided(o, e, cell, cx, cz, x, z, h)


def read_safetensors(path: Union[str, os.PathLike]) -> Tuple[Dict[str, np.ndarray], Dict[str, str]]:
    """Every tensor of a safetensors file as numpy arrays, and its metadata."""
    return _ovexp.read_safetensors(os.fspath(path))
