//! `ovexp._ovexp`: the Python extension (PyO3). It owns the boundary only — array
//! conversion, error translation, panic containment — and calls the library for everything
//! else, so Python and the CLI run the same code. The documented API is `python/ovexp/*.py`
//! (thin wrappers that accept any array-like) and `python/ovexp/_ovexp.pyi`.
//!
//! Errors: the library's [`ovexp::Error`] becomes `FileNotFoundError` / `OSError` (I/O),
//! `ValueError` (malformed files, bad arguments) or `RuntimeError` (a computation failed),
//! with the library's message (it names the file and says how to fix it). Every entry point
//! runs inside [`guard`]: a Rust panic (a bug) reaches Python as a `RuntimeError` saying so,
//! never as an abort or a `BaseException` that `except Exception` would miss.

use std::collections::HashMap;
use std::path::PathBuf;
use std::sync::{Arc, Mutex};


use numpy::ndarray::{Array1, Array2, Array3};
use numpy::{IntoPyArray, PyArray1, PyArray2, PyArray3, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::exceptions::{PyFileNotFoundError, PyIndexError, PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use ovexp::Error;
use ovexp::embed::EmbeddingTable;
use ovexp::embed::langmap::{ClassWeights, VisionMapper, language_map};
use ovexp::mapping::{CategoricalMap, Level, MapConfig, MapFrame};
use ovexp::scene::Band;
use ovexp::sim::sensor::CameraConfig;
use ovexp::sim::{AgentConfig, NavGrid, Pose};
use ovexp::store::{Dataset, EpisodeMaps};

/// The library's error as the Python exception that fits it.
fn py_err(e: Error) -> PyErr {
    let msg = e.to_string();
    match &e {
        Error::Io { cause, .. } if cause.kind() == std::io::ErrorKind::NotFound => PyFileNotFoundError::new_err(msg),
        Error::Io { .. } => PyOSError::new_err(msg),
        Error::Parse { .. } | Error::Format { .. } | Error::Config(_) => PyValueError::new_err(msg),
        Error::Runtime(_) => PyRuntimeError::new_err(msg),
    }
}

fn value_err(msg: impl Into<String>) -> PyErr {
    PyValueError::new_err(msg.into())
}

/// The most one array may take (bytes): a larger request is refused with a `MemoryError`
/// naming it, instead of an allocation failure that aborts the interpreter.
const MAX_ARRAY_BYTES: u128 = 32 << 30;

fn check_bytes(elements: &[usize], bytes_each: usize, what: &str) -> PyResult<()> {
    let total = elements.iter().fold(bytes_each as u128, |a, &e| a.saturating_mul(e as u128));
    if total > MAX_ARRAY_BYTES {
        return Err(pyo3::exceptions::PyMemoryError::new_err(format!("{what} would take {:.1} GB (shape {elements:?}); ovexp refuses arrays over {} GB: use a smaller map or feature size", total as f64 / 1e9, MAX_ARRAY_BYTES >> 30)));
    }
    Ok(())
}

fn finite(values: &[(f32, &str)]) -> PyResult<()> {
    match values.iter().find(|(v, _)| !v.is_finite()) {
        Some((v, name)) => Err(value_err(format!("{name} is {v}: it must be a finite number"))),
        None => Ok(()),
    }
}

/// Runs `f`, turning a panic into a `RuntimeError` that says it is a bug.
fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match std::panic::catch_unwind(std::panic::AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(p) => {
            let msg = p.downcast_ref::<&str>().map(|s| s.to_string()).or_else(|| p.downcast_ref::<String>().cloned()).unwrap_or_else(|| "unknown panic".into());
            Err(PyRuntimeError::new_err(format!("ovexp internal error (a bug; please report it with the call that caused it): {msg}")))
        }
    }
}

fn slice<'a, T: numpy::Element, D: numpy::ndarray::Dimension>(a: &'a numpy::PyReadonlyArray<'_, T, D>, what: &str) -> PyResult<&'a [T]> {
    a.as_slice().map_err(|_| value_err(format!("{what} must be a C-contiguous array (numpy.ascontiguousarray)")))
}

fn arr2<T: numpy::Element>(py: Python<'_>, v: Vec<T>, shape: (usize, usize)) -> Bound<'_, PyArray2<T>> {
    Array2::from_shape_vec(shape, v).expect("shape matches data").into_pyarray(py)
}

fn arr3<T: numpy::Element>(py: Python<'_>, v: Vec<T>, shape: (usize, usize, usize)) -> Bound<'_, PyArray3<T>> {
    Array3::from_shape_vec(shape, v).expect("shape matches data").into_pyarray(py)
}

fn arr1<T: numpy::Element>(py: Python<'_>, v: Vec<T>) -> Bound<'_, PyArray1<T>> {
    Array1::from_vec(v).into_pyarray(py)
}

/// A map's categories as COO arrays from Python: `(cells u32, categories u16, values u8)`.
type Coo<'py> = (PyReadonlyArray1<'py, u32>, PyReadonlyArray1<'py, u16>, PyReadonlyArray1<'py, u8>);

/// A categorical map from its planes and categories as COO (`cells`, `categories`, `values`).
fn categorical(obstacle: &PyReadonlyArray2<'_, u8>, explored: &PyReadonlyArray2<'_, u8>, n: usize, semantic: &Coo<'_>) -> PyResult<CategoricalMap> {
    let size = obstacle.shape()[0];
    if obstacle.shape() != [size, size] || explored.shape() != [size, size] {
        return Err(value_err(format!("obstacle and explored must both be (M, M); got {:?} and {:?}", obstacle.shape(), explored.shape())));
    }
    let (obstacle, explored) = (slice(obstacle, "obstacle")?, slice(explored, "explored")?);
    let (cells, cats, vals) = (slice(&semantic.0, "cells")?, slice(&semantic.1, "categories")?, slice(&semantic.2, "values")?);
    if obstacle.len() != size * size || explored.len() != size * size {
        return Err(value_err(format!("obstacle and explored must be ({size}, {size})")));
    }
    if cells.len() != cats.len() || cells.len() != vals.len() {
        return Err(value_err("the semantic COO arrays (cells, categories, values) must have one length"));
    }
    let mut map = CategoricalMap::new(MapFrame { center_x: 0.0, center_z: 0.0, size, cell: 0.05 }, n);
    map.obstacle.copy_from_slice(obstacle);
    map.explored.copy_from_slice(explored);
    for ((&c, &k), &v) in cells.iter().zip(cats).zip(vals) {
        if c as usize >= size * size || k as usize >= n {
            return Err(value_err(format!("semantic entry (cell {c}, category {k}) lies outside a {size}×{size} map of {n} categories")));
        }
        if v > 0 {
            map.semantic.insert((c, k), v);
        }
    }
    Ok(map)
}

/// COO of a categorical map's categories: cells (u32), categories (u16), values (u8).
fn coo(map: &CategoricalMap) -> (Vec<u32>, Vec<u16>, Vec<u8>) {
    let sem = map.semantic_sorted();
    (sem.iter().map(|s| s.0).collect(), sem.iter().map(|s| s.1).collect(), sem.iter().map(|s| s.2).collect())
}

/// Dense `(N, M, M)` category planes ([`CategoricalMap::to_dense`] without its obstacle and
/// explored planes).
fn dense_categories(map: &CategoricalMap) -> Vec<u8> {
    let mut dense = map.to_dense();
    dense.split_off(2 * map.frame.size * map.frame.size)
}

// ---------------------------------------------------------------------------------------------
// Dataset

/// A dataset folder written by `ovexp-data generate` (random access, checked records).
#[pyclass(name = "Dataset", module = "ovexp._ovexp", frozen)]
struct PyDataset {
    ds: Dataset,
    /// The last decoded episode (samples of one episode share a record).
    cache: Mutex<Option<(usize, Arc<EpisodeMaps>)>>,
}

impl PyDataset {
    fn episode_maps(&self, i: usize) -> PyResult<Arc<EpisodeMaps>> {
        if let Some((j, m)) = self.cache.lock().expect("cache lock").as_ref() {
            if *j == i {
                return Ok(m.clone());
            }
        }
        let maps = Arc::new(self.ds.read_episode(i).map_err(py_err)?);
        *self.cache.lock().expect("cache lock") = Some((i, maps.clone()));
        Ok(maps)
    }
}

/// The manifest's episodes as a list of dicts.
fn episode_list<'py>(ds: &Dataset, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
    let list = PyList::empty(py);
    for (i, e) in ds.manifest.episodes.iter().enumerate() {
        let d = PyDict::new(py);
        d.set_item("index", i)?;
        d.set_item("scene", &e.scene)?;
        d.set_item("split", ds.scene_split(&e.scene).unwrap_or(""))?;
        d.set_item("episode", e.episode)?;
        d.set_item("storey", e.storey)?;
        d.set_item("floor_height", e.floor_height)?;
        d.set_item("start", (e.start.x, e.start.z, e.start.heading))?;
        d.set_item("steps", e.steps.clone())?;
        d.set_item("coverage", e.floor_coverage)?;
        d.set_item("samples", e.steps.len().saturating_sub(1))?;
        list.append(d)?;
    }
    Ok(list)
}

#[pymethods]
impl PyDataset {
    #[new]
    fn new(path: PathBuf) -> PyResult<Self> {
        guard(|| Ok(PyDataset { ds: Dataset::open(&path).map_err(py_err)?, cache: Mutex::new(None) }))
    }

    #[getter]
    fn path(&self) -> String {
        self.ds.root.display().to_string()
    }

    #[getter]
    fn categories(&self) -> Vec<String> {
        self.ds.manifest.vocab.categories.clone()
    }

    #[getter]
    fn other(&self) -> String {
        self.ds.manifest.vocab.other.clone()
    }

    /// The generation config (`manifest.json`'s `config`) as a JSON string.
    fn config_json(&self) -> String {
        self.ds.manifest.config.to_string()
    }

    /// Scene id → split.
    fn scene_splits(&self) -> HashMap<String, String> {
        self.ds.manifest.scenes.iter().filter(|s| s.status == "ok").map(|s| (s.id.clone(), s.split.clone())).collect()
    }

    /// Every episode record as a dict.
    fn episodes<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyList>> {
        guard(|| episode_list(&self.ds, py))
    }

    /// `(episode, snapshot)` of every input sample, of one split or all.
    #[pyo3(signature = (split=None))]
    fn samples(&self, split: Option<&str>) -> PyResult<Vec<(usize, usize)>> {
        guard(|| Ok(self.ds.samples(split).into_iter().map(|s| (s.episode, s.snapshot)).collect()))
    }

    /// One sample as a dict of numpy arrays (see `ovexp.Dataset.sample`).
    #[pyo3(signature = (episode, snapshot, sparse=false))]
    fn sample<'py>(&self, py: Python<'py>, episode: usize, snapshot: usize, sparse: bool) -> PyResult<Bound<'py, PyDict>> {
        guard(|| {
            if episode >= self.ds.manifest.episodes.len() {
                return Err(PyIndexError::new_err(format!("episode {episode} out of range ({} episodes)", self.ds.manifest.episodes.len())));
            }
            let maps = py.detach(|| self.episode_maps(episode))?;
            let inputs = maps.snapshots.len().saturating_sub(1);
            if snapshot >= inputs {
                return Err(PyIndexError::new_err(format!("episode {episode} has {inputs} input snapshots, not {}", snapshot + 1)));
            }
            let e = &self.ds.manifest.episodes[episode];
            let map = &maps.snapshots[snapshot];
            let m = map.frame.size;
            let d = PyDict::new(py);
            d.set_item("obstacle", arr2(py, map.obstacle.clone(), (m, m)))?;
            d.set_item("explored", arr2(py, map.explored.clone(), (m, m)))?;
            let gt = &maps.ground_truth;
            if sparse {
                let (c, k, v) = coo(map);
                d.set_item("semantic", (arr1(py, c), arr1(py, k), arr1(py, v)))?;
                let (c, k, v) = coo(gt);
                d.set_item("ground_truth", (arr1(py, c), arr1(py, k), arr1(py, v)))?;
            } else {
                d.set_item("semantic", arr3(py, dense_categories(map), (map.categories, m, m)))?;
                d.set_item("ground_truth", arr3(py, dense_categories(gt), (gt.categories, gt.frame.size, gt.frame.size)))?;
            }
            let traj: Vec<f32> = maps.trajectory.iter().flat_map(|p| [p.x, p.z, p.heading]).collect();
            d.set_item("trajectory", arr2(py, traj, (maps.trajectory.len(), 3)))?;
            let cell = maps.agent_cell(snapshot);
            d.set_item("agent_cell", cell.map(|c| (c / m, c % m)))?;
            d.set_item("step", maps.steps[snapshot])?;
            d.set_item("scene", &e.scene)?;
            d.set_item("split", self.ds.scene_split(&e.scene).unwrap_or(""))?;
            d.set_item("episode", episode)?;
            d.set_item("snapshot", snapshot)?;
            d.set_item("storey", e.storey)?;
            d.set_item("map_center", (map.frame.center_x, map.frame.center_z))?;
            d.set_item("cell", map.frame.cell)?;
            d.set_item("sparse", sparse)?;
            Ok(d)
        })
    }

    /// Checks every record (see `ovexp-data verify`); returns the number checked.
    fn verify(&self, py: Python<'_>) -> PyResult<usize> {
        guard(|| py.detach(|| self.ds.verify()).map_err(py_err))
    }
}

// ---------------------------------------------------------------------------------------------
// Embedding tables and language maps

/// An embedding table (`ovexp-data embed`): category names → text embeddings.
#[pyclass(name = "EmbeddingTable", module = "ovexp._ovexp", frozen)]
struct PyEmbeddingTable {
    table: EmbeddingTable,
}

#[pymethods]
impl PyEmbeddingTable {
    #[new]
    fn new(path: PathBuf) -> PyResult<Self> {
        guard(|| Ok(PyEmbeddingTable { table: EmbeddingTable::load(&path).map_err(py_err)? }))
    }

    #[getter]
    fn names(&self) -> Vec<String> {
        self.table.names.clone()
    }
    #[getter]
    fn dim(&self) -> usize {
        self.table.dim
    }
    #[getter]
    fn encoder(&self) -> String {
        self.table.encoder.clone()
    }
    #[getter]
    fn prompt(&self) -> String {
        self.table.prompt.clone()
    }
    #[getter]
    fn normalized(&self) -> bool {
        self.table.normalized
    }

    fn get<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyArray1<f32>>> {
        guard(|| Ok(arr1(py, self.table.get(name).map_err(|e| pyo3::exceptions::PyKeyError::new_err(e.to_string()))?.to_vec())))
    }

    fn __contains__(&self, name: &str) -> bool {
        self.table.contains(name)
    }

    fn __len__(&self) -> usize {
        self.table.names.len()
    }

    /// `[K + 1, C]`: the rows of `categories` in order, then `other`'s.
    fn class_table<'py>(&self, py: Python<'py>, categories: Vec<String>, other: &str) -> PyResult<Bound<'py, PyArray2<f32>>> {
        guard(|| {
            let t = ovexp::embed::langmap::class_table(&self.table, &categories, other).map_err(py_err)?;
            Ok(arr2(py, t, (categories.len() + 1, self.table.dim)))
        })
    }
}

/// COO `(cells u32, categories u16, values u8)` of dense `(N, M, M)` u8 category planes.
#[pyfunction]
fn coo_from_dense<'py>(py: Python<'py>, semantic: PyReadonlyArray3<'py, u8>) -> PyResult<(Bound<'py, PyArray1<u32>>, Bound<'py, PyArray1<u16>>, Bound<'py, PyArray1<u8>>)> {
    guard(|| {
        let s = semantic.shape().to_vec();
        if s[1] != s[2] {
            return Err(value_err(format!("semantic must be (N, M, M), got {s:?}")));
        }
        if s[0] > u16::MAX as usize {
            return Err(value_err(format!("semantic has {} categories; at most {} are supported", s[0], u16::MAX)));
        }
        let data = slice(&semantic, "semantic")?;
        let plane = s[1] * s[2];
        let (cells, cats, vals) = py.detach(|| {
            let (mut cells, mut cats, mut vals) = (Vec::new(), Vec::new(), Vec::new());
            for k in 0..s[0] {
                for (c, &v) in data[k * plane..(k + 1) * plane].iter().enumerate() {
                    if v > 0 {
                        cells.push(c as u32);
                        cats.push(k as u16);
                        vals.push(v);
                    }
                }
            }
            (cells, cats, vals)
        });
        Ok((arr1(py, cells), arr1(py, cats), arr1(py, vals)))
    })
}

/// Eq. 1 from a categorical map given as planes + COO categories.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
fn language_map_coo<'py>(py: Python<'py>, obstacle: PyReadonlyArray2<'py, u8>, explored: PyReadonlyArray2<'py, u8>, semantic: Coo<'py>, num_categories: usize, class_table: PyReadonlyArray2<'py, f32>) -> PyResult<Bound<'py, PyArray3<f32>>> {
    guard(|| {
        let m = obstacle.shape()[0];
        if obstacle.shape() != [m, m] {
            return Err(value_err(format!("obstacle must be square (M, M), got {:?}", obstacle.shape())));
        }
        let ts = class_table.shape().to_vec();
        if num_categories >= u16::MAX as usize || ts[0] != num_categories + 1 {
            return Err(value_err(format!("the class table has {} rows; a map of {num_categories} categories needs {} (categories, then other)", ts[0], num_categories + 1)));
        }
        let map = categorical(&obstacle, &explored, num_categories, &semantic)?;
        let table = slice(&class_table, "class_table")?;
        if table.iter().any(|v| !v.is_finite()) {
            return Err(value_err("the class table holds NaN or infinite values"));
        }
        let dim = ts[1];
        check_bytes(&[dim + 2, m, m], 4, "the language map")?;
        let out = py.detach(|| language_map(&ClassWeights::from_map(&map), table, dim, 0, 0, m, m));
        Ok(arr3(py, out, (dim + 2, m, m)))
    })
}

// ---------------------------------------------------------------------------------------------
// Vision maps (Eq. 2)

fn camera_from_json(json: Option<&str>) -> PyResult<CameraConfig> {
    let c: CameraConfig = match json {
        None => CameraConfig::default(),
        Some(j) => serde_json::from_str(j).map_err(|e| value_err(format!("camera: {e} (keys: width, height, hfov_degrees, camera_height, min_depth, max_depth; finite numbers)")))?,
    };
    finite(&[(c.hfov_degrees, "camera hfov_degrees"), (c.camera_height, "camera camera_height"), (c.min_depth, "camera min_depth"), (c.max_depth, "camera max_depth")])?;
    if c.width == 0 || c.height == 0 || c.width > 8192 || c.height > 8192 || !(c.hfov_degrees > 0.0 && c.hfov_degrees < 180.0) || !(c.min_depth >= 0.0 && c.max_depth > c.min_depth && c.max_depth <= 100.0) {
        return Err(value_err(format!("camera {c:?}: 0 < width, height ≤ 8192, 0 < hfov_degrees < 180 and 0 ≤ min_depth < max_depth ≤ 100 are needed")));
    }
    Ok(c)
}

fn map_config_from_json(json: Option<&str>) -> PyResult<MapConfig> {
    let c: MapConfig = match json {
        None => MapConfig::default(),
        Some(j) => serde_json::from_str(j).map_err(|e| value_err(format!("map config: {e}")))?,
    };
    finite(&[(c.obstacle_min, "map obstacle_min"), (c.category_min, "map category_min"), (c.footprint_radius, "map footprint_radius")])?;
    let positive = [(c.obstacle_threshold, "obstacle_threshold"), (c.explored_threshold, "explored_threshold"), (c.category_threshold, "category_threshold")];
    if let Some((v, name)) = positive.iter().find(|(v, _)| !(*v > 0.0 && v.is_finite())) {
        return Err(value_err(format!("map {name} is {v}: it must be a finite number > 0")));
    }
    if !(0.0..=5.0).contains(&c.footprint_radius) {
        return Err(value_err(format!("map footprint_radius {} must lie in [0, 5] m", c.footprint_radius)));
    }
    Ok(c)
}

/// The Eq. 2 vision map (see `ovexp.VisionMap`).
#[pyclass(name = "VisionMap", module = "ovexp._ovexp")]
struct PyVisionMap {
    mapper: VisionMapper,
}

#[pymethods]
impl PyVisionMap {
    #[new]
    #[pyo3(signature = (size, cell, dim, encoder, center_x=0.0, center_z=0.0, camera_json=None, map_json=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(size: usize, cell: f32, dim: usize, encoder: &str, center_x: f32, center_z: f32, camera_json: Option<&str>, map_json: Option<&str>) -> PyResult<Self> {
        guard(|| {
            if size == 0 || size > 16384 || !(cell > 0.0 && cell.is_finite()) || dim == 0 {
                return Err(value_err(format!("VisionMap needs 0 < size ≤ 16384, a finite cell > 0 and dim > 0 (got size {size}, cell {cell}, dim {dim})")));
            }
            finite(&[(center_x, "center x"), (center_z, "center z")])?;
            check_bytes(&[dim + 3, size, size], 4, "the vision map")?;
            let camera = camera_from_json(camera_json)?;
            let mut map = map_config_from_json(map_json)?;
            map.size = size;
            map.cell = cell;
            let frame = MapFrame { center_x, center_z, size, cell };
            Ok(PyVisionMap { mapper: VisionMapper::new(frame, map, camera, dim, encoder) })
        })
    }

    /// Adds one frame; returns the number of points that added a feature.
    #[pyo3(signature = (features, depth, x, z, heading, feet=0.0, band_bottom=None, band_top=None))]
    #[allow(clippy::too_many_arguments)]
    fn update(&mut self, py: Python<'_>, features: PyReadonlyArray3<'_, f32>, depth: PyReadonlyArray2<'_, f32>, x: f32, z: f32, heading: f32, feet: f32, band_bottom: Option<f32>, band_top: Option<f32>) -> PyResult<usize> {
        guard(|| {
            let fs = features.shape().to_vec();
            let ds = depth.shape().to_vec();
            let cam = self.mapper.camera;
            if ds != [cam.height, cam.width] {
                return Err(value_err(format!("depth is {:?} but the camera is (height, width) = ({}, {}): pass camera=dict(width=…, height=…) to VisionMap", ds, cam.height, cam.width)));
            }
            finite(&[(x, "pose x"), (z, "pose z"), (heading, "pose heading"), (feet, "feet")])?;
            if band_bottom.is_some_and(f32::is_nan) || band_top.is_some_and(|t| !t.is_finite()) {
                return Err(value_err("band: bottom and top must be numbers (top finite)"));
            }
            let band = Band { bottom: band_bottom.unwrap_or(f32::NEG_INFINITY), top: band_top };
            let f = slice(&features, "features")?;
            let d = slice(&depth, "depth")?;
            let mapper = &mut self.mapper;
            py.detach(|| mapper.update(f, fs[0], fs[1], d, Pose { x, z, heading }, Level { feet, band })).map_err(value_err)
        })
    }

    #[getter]
    fn dim(&self) -> usize {
        self.mapper.acc.dim
    }
    #[getter]
    fn size(&self) -> usize {
        self.mapper.acc.size
    }
    #[getter]
    fn cell(&self) -> f32 {
        self.mapper.planes.frame.cell
    }
    #[getter]
    fn encoder(&self) -> String {
        self.mapper.acc.encoder.clone()
    }
    #[getter]
    fn center(&self) -> (f32, f32) {
        (self.mapper.planes.frame.center_x, self.mapper.planes.frame.center_z)
    }
    #[getter]
    fn camera_json(&self) -> String {
        serde_json::to_string(&self.mapper.camera).expect("serialise")
    }

    /// `(C, M, M)` running means.
    #[getter]
    fn features<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<f32>> {
        let a = &self.mapper.acc;
        arr3(py, a.mean.clone(), (a.dim, a.size, a.size))
    }
    /// `(M, M)` points averaged per cell.
    #[getter]
    fn counts<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<u32>> {
        let a = &self.mapper.acc;
        arr2(py, a.count.clone(), (a.size, a.size))
    }
    #[getter]
    fn obstacle<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        let a = &self.mapper.acc;
        arr2(py, a.obstacle.clone(), (a.size, a.size))
    }
    #[getter]
    fn explored<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f32>> {
        let a = &self.mapper.acc;
        arr2(py, a.explored.clone(), (a.size, a.size))
    }

    /// `(C + 2, M, M)`: obstacle, explored, features (explored cells without a feature hold
    /// `background` when given).
    #[pyo3(signature = (background=None))]
    fn to_map<'py>(&self, py: Python<'py>, background: Option<PyReadonlyArray1<'py, f32>>) -> PyResult<Bound<'py, PyArray3<f32>>> {
        guard(|| {
            let a = &self.mapper.acc;
            let bg = match &background {
                Some(b) => {
                    let s = slice(b, "background")?;
                    if s.len() != a.dim || s.iter().any(|v| !v.is_finite()) {
                        return Err(value_err(format!("background must be {} finite values (the map's feature size), got {}", a.dim, s.len())));
                    }
                    Some(s)
                }
                None => None,
            };
            Ok(arr3(py, self.mapper.to_map(bg), (a.dim + 2, a.size, a.size)))
        })
    }

    /// Saves as safetensors (`map` `[C + 2, M, M]`, metadata `encoder`), what
    /// `ovexp-eval` reads as a feature map.
    fn save(&self, path: PathBuf) -> PyResult<()> {
        guard(|| self.mapper.acc.save(&path).map_err(py_err))
    }
}

// ---------------------------------------------------------------------------------------------
// The predictor

/// A checkpoint ready for inference (see `ovexp.Predictor`).
#[pyclass(name = "Predictor", module = "ovexp._ovexp", frozen)]
struct PyPredictor {
    /// Boxed: the predictor holds 64-byte-aligned burn state, and a Python object's memory is
    /// only 16-byte aligned. Queries take `&self` (no lock), so threads can predict at once with
    /// the GIL released.
    inner: Box<ovexp::eval::policy::Predictor>,
    config_json: String,
}

impl PyPredictor {
    fn with<T>(&self, f: impl FnOnce(&ovexp::eval::policy::Predictor) -> PyResult<T>) -> PyResult<T> {
        guard(|| f(&self.inner))
    }
}

#[pymethods]
impl PyPredictor {
    #[new]
    #[pyo3(signature = (path, views=1))]
    fn new(py: Python<'_>, path: PathBuf, views: usize) -> PyResult<Self> {
        guard(|| {
            if !ovexp::eval::policy::TTA_VIEWS.contains(&views) {
                return Err(value_err(format!("views must be one of {:?}, got {views}", ovexp::eval::policy::TTA_VIEWS)));
            }
            let p = py.detach(|| ovexp::eval::policy::Predictor::load(&path)).map_err(py_err)?.with_views(views);
            let config_json = serde_json::to_string(&p.config).expect("serialise");
            Ok(PyPredictor { inner: Box::new(p), config_json })
        })
    }

    #[getter]
    fn path(&self) -> PyResult<String> {
        self.with(|p| Ok(p.path.display().to_string()))
    }
    /// The model config as a JSON string.
    #[getter]
    fn config_json(&self) -> String {
        self.config_json.clone()
    }
    #[getter]
    fn categories(&self) -> PyResult<Vec<String>> {
        self.with(|p| Ok(p.categories.clone()))
    }
    #[getter]
    fn other(&self) -> PyResult<String> {
        self.with(|p| Ok(p.other.clone()))
    }
    /// Side of the map window the model reads (map cells).
    #[getter]
    fn window(&self) -> PyResult<usize> {
        self.with(|p| Ok(p.config.window()))
    }
    #[getter]
    fn encoder(&self) -> PyResult<String> {
        self.with(|p| Ok(p.table.encoder.clone()))
    }
    #[getter]
    fn table_names(&self) -> PyResult<Vec<String>> {
        self.with(|p| Ok(p.table.names.clone()))
    }

    fn goal_embedding<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let v = self.with(|p| p.goal_embedding(name).map_err(|e| pyo3::exceptions::PyKeyError::new_err(e.to_string())))?;
        Ok(arr1(py, v))
    }

    /// `[K + 1, C]` class embeddings (categories, then other) the model's maps are made of.
    fn class_table<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        self.with(|p| {
            let t = ovexp::embed::langmap::class_table(&p.table, &p.categories, &p.other).map_err(py_err)?;
            Ok(arr2(py, t, (p.categories.len() + 1, p.table.dim)))
        })
    }

    /// Probabilities `(M, M)` for a categorical map (planes + COO), the window centred on
    /// `center_cell` — the path `ovexp-eval` runs.
    #[allow(clippy::too_many_arguments)]
    fn predict_categorical<'py>(&self, py: Python<'py>, obstacle: PyReadonlyArray2<'py, u8>, explored: PyReadonlyArray2<'py, u8>, semantic: Coo<'py>, center_cell: usize, goal: PyReadonlyArray1<'py, f32>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        guard(|| {
            let m = obstacle.shape()[0];
            let g = slice(&goal, "goal")?;
            self.with(|p| {
                let n = p.categories.len();
                p.check_goal(g).map_err(py_err)?;
                if m * m <= center_cell {
                    return Err(value_err(format!("center cell {center_cell} lies outside the {m}×{m} map")));
                }
                if p.config.window() > m {
                    return Err(value_err(format!("the model reads a window of {} cells but the map is {m} cells wide", p.config.window())));
                }
                let map = categorical(&obstacle, &explored, n, &semantic)?;
                let out = py.detach(|| p.probabilities(&map, center_cell, g));
                Ok(arr2(py, out, (m, m)))
            })
        })
    }

    /// Probabilities `(M, M)` for a dense `(C + 2, M, M)` language or vision map.
    fn predict_dense<'py>(&self, py: Python<'py>, map: PyReadonlyArray3<'py, f32>, center_cell: usize, goal: PyReadonlyArray1<'py, f32>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        guard(|| {
            let s = map.shape().to_vec();
            if s[1] != s[2] {
                return Err(value_err(format!("the map must be (C + 2, M, M), got {s:?}")));
            }
            if s[1] * s[2] <= center_cell {
                return Err(value_err(format!("center cell {center_cell} lies outside the {}×{} map", s[1], s[2])));
            }
            let (x, g) = (slice(&map, "map")?, slice(&goal, "goal")?);
            self.with(|p| {
                let out = py.detach(|| p.probabilities_dense(x, s[1], center_cell, g)).map_err(py_err)?;
                Ok(arr2(py, out, (s[1], s[1])))
            })
        })
    }

    /// Raw logits `(S, S)` for one model input `(C + 2, S, S)`.
    fn logits<'py>(&self, py: Python<'py>, x: PyReadonlyArray3<'py, f32>, goal: PyReadonlyArray1<'py, f32>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        guard(|| {
            let s = x.shape().to_vec();
            if s[1] != s[2] {
                return Err(value_err(format!("the model input must be (C + 2, S, S), got {s:?}")));
            }
            let (xs, g) = (slice(&x, "x")?, slice(&goal, "goal")?);
            self.with(|p| {
                let out = py.detach(|| p.logits(xs, s[1], g)).map_err(py_err)?;
                Ok(arr2(py, out, (s[1], s[1])))
            })
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Eq. 6

/// Eq. 6 on the planning grid `ovexp-eval` plans on: returns the chosen map cell (the centre of
/// the chosen planning cell) or `None` when nothing unexplored is reachable.
#[pyfunction]
#[pyo3(signature = (prob, obstacle, explored, agent_cell, lam=5.0, cell=0.05, exclude_radius=0.75))]
fn select_long_term_goal<'py>(
    py: Python<'py>,
    prob: PyReadonlyArray2<'py, f32>,
    obstacle: PyReadonlyArray2<'py, u8>,
    explored: PyReadonlyArray2<'py, u8>,
    agent_cell: usize,
    lam: f32,
    cell: f32,
    exclude_radius: f32,
) -> PyResult<Option<usize>> {
    guard(|| {
        let m = prob.shape()[0];
        if prob.shape() != [m, m] || obstacle.shape() != [m, m] || explored.shape() != [m, m] {
            return Err(value_err(format!("prob, obstacle and explored must all be (M, M); got {:?}, {:?}, {:?}", prob.shape(), obstacle.shape(), explored.shape())));
        }
        if agent_cell >= m * m {
            return Err(value_err(format!("agent cell {agent_cell} lies outside the {m}×{m} map")));
        }
        if !(lam > 0.0 && lam.is_finite()) || !(cell >= 1e-3 && cell.is_finite()) || !(exclude_radius >= 0.0 && exclude_radius <= m as f32 * cell) {
            return Err(value_err(format!("lam must be finite and > 0, cell finite and ≥ 0.001 m, exclude_radius in [0, the map's side] (got {lam}, {cell}, {exclude_radius})")));
        }
        let p = slice(&prob, "prob")?;
        if let Some(i) = p.iter().position(|v| v.is_nan()) {
            return Err(value_err(format!("prob holds NaN (cell {i}); Eq. 6 cannot rank NaN")));
        }
        let map = nav_map(&obstacle, &explored, cell, (0.0, 0.0))?;
        Ok(py.detach(|| {
            let mut grid = ovexp::plan::PlanGrid::new(&map, std::iter::empty());
            let agent = grid.of(agent_cell, m);
            // as the explorer prepares it: the agent's cell freed, goals within reach excluded
            grid.free(agent);
            grid.exclude_near(agent, exclude_radius);
            let cp = ovexp::eval::policy::coarse_probabilities(p, m, grid.side);
            ovexp::plan::select_long_term_goal(&cp, &grid.passable, &grid.explored, grid.side, grid.side, agent, grid.cell, lam).map(|g| grid.center(g, m))
        }))
    })
}

/// The toolkit's local navigator (what `ovexp-eval`'s agent walks to its long-term goals
/// with): a geodesic distance field over the planning grid, followed downhill, steered with
/// the discrete actions; blocked forward moves become obstacles.
#[pyclass(name = "Navigator", module = "ovexp._ovexp")]
struct PyNavigator {
    nav: ovexp::plan::Navigator,
    step: usize,
}

fn nav_map(obstacle: &PyReadonlyArray2<'_, u8>, explored: &PyReadonlyArray2<'_, u8>, cell: f32, center: (f32, f32)) -> PyResult<CategoricalMap> {
    let m = obstacle.shape()[0];
    finite(&[(cell, "cell"), (center.0, "map center x"), (center.1, "map center z")])?;
    if cell < 1e-3 {
        return Err(value_err(format!("cell {cell} must be ≥ 0.001 m (the map's cell size; 0.05 for the toolkit's maps)")));
    }
    if obstacle.shape() != [m, m] || explored.shape() != [m, m] || m % ovexp::plan::CELLS != 0 {
        return Err(value_err(format!("obstacle and explored must be (M, M) with M a multiple of {}; got {:?}, {:?}", ovexp::plan::CELLS, obstacle.shape(), explored.shape())));
    }
    let mut map = CategoricalMap::new(MapFrame { center_x: center.0, center_z: center.1, size: m, cell }, 0);
    map.obstacle.copy_from_slice(slice(obstacle, "obstacle")?);
    map.explored.copy_from_slice(slice(explored, "explored")?);
    Ok(map)
}

#[pymethods]
impl PyNavigator {
    #[new]
    fn new() -> Self {
        PyNavigator { nav: Default::default(), step: 0 }
    }

    /// The next action (`move_forward`, `turn_left`, `turn_right`) from pose `(x, z, heading)`
    /// towards map cell `goal_cell`, or `None` when the goal is unreachable on the map.
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (obstacle, explored, cell, center_x, center_z, x, z, heading, goal_cell))]
    fn act(&mut self, obstacle: PyReadonlyArray2<'_, u8>, explored: PyReadonlyArray2<'_, u8>, cell: f32, center_x: f32, center_z: f32, x: f32, z: f32, heading: f32, goal_cell: usize) -> PyResult<Option<String>> {
        guard(|| {
            let map = nav_map(&obstacle, &explored, cell, (center_x, center_z))?;
            let m = map.frame.size;
            if goal_cell >= m * m {
                return Err(value_err(format!("goal cell {goal_cell} lies outside the {m}×{m} map")));
            }
            finite(&[(x, "pose x"), (z, "pose z"), (heading, "pose heading")])?;
            let pose = Pose { x, z, heading };
            let agent = map.frame.cell_of(x, z).ok_or_else(|| value_err(format!("the agent ({x}, {z}) is off the map")))? as usize;
            self.step += 1;
            let mut grid = ovexp::plan::PlanGrid::new(&map, self.nav.collisions.cells());
            let (a, g) = (grid.of(agent, m), grid.of(goal_cell, m));
            // as the explorer prepares it: the agent stands in its cell, so it is passable
            grid.free(a);
            Ok(self.nav.act(&grid, &map, pose, a, &[g]).map(|a| {
                match a {
                    ovexp::sim::Action::MoveForward => "move_forward",
                    ovexp::sim::Action::TurnLeft => "turn_left",
                    ovexp::sim::Action::TurnRight => "turn_right",
                    ovexp::sim::Action::Stop => "stop",
                }
                .to_string()
            }))
        })
    }

    /// Records that the last `move_forward` from pose `(x, z, heading)` was blocked.
    #[allow(clippy::too_many_arguments)]
    fn collided(&mut self, obstacle: PyReadonlyArray2<'_, u8>, explored: PyReadonlyArray2<'_, u8>, cell: f32, center_x: f32, center_z: f32, x: f32, z: f32, heading: f32) -> PyResult<()> {
        guard(|| {
            let map = nav_map(&obstacle, &explored, cell, (center_x, center_z))?;
            finite(&[(x, "pose x"), (z, "pose z"), (heading, "pose heading")])?;
            let m = map.frame.size;
            let agent = map.frame.cell_of(x, z).ok_or_else(|| value_err(format!("the agent ({x}, {z}) is off the map")))? as usize;
            let grid = ovexp::plan::PlanGrid::new(&map, self.nav.collisions.cells());
            self.nav.collided(&grid, &map, Pose { x, z, heading }, grid.of(agent, m), self.step);
            Ok(())
        })
    }
}

// ---------------------------------------------------------------------------------------------
// A simulator for stub environments (tests, examples): our depth camera in a scene.

/// An agent in an HM3DSem-style scene with the toolkit's depth camera and per-pixel category
/// labels (see `ovexp.testing.StubHabitatEnv`).
#[pyclass(name = "Simulator", module = "ovexp._ovexp")]
struct PySimulator {
    categories: Vec<String>,
    labels: Vec<ovexp::vocab::Label>,
    nav: NavGrid,
    spans: ovexp::sim::sensor::SpanScene,
    band: Band,
    camera: CameraConfig,
    agent: AgentConfig,
    pose: Pose,
    present: Vec<String>,
}

#[pymethods]
impl PySimulator {
    #[new]
    #[pyo3(signature = (scene, storey=0, camera_json=None))]
    fn new(py: Python<'_>, scene: PathBuf, storey: usize, camera_json: Option<&str>) -> PyResult<Self> {
        guard(|| {
            let camera = camera_from_json(camera_json)?;
            let vocab = ovexp::vocab::Vocabulary::embedded();
            let src = ovexp::scene::source::discover(&scene).map_err(py_err)?.into_iter().next().ok_or_else(|| value_err(format!("{}: no *.semantic.glb scene here", scene.display())))?;
            let sc = py.detach(|| ovexp::scene::load(&src, vocab, &ovexp::scene::LoadOptions::default())).map_err(py_err)?;
            let st = sc.storeys.get(storey).ok_or_else(|| value_err(format!("{}: storey {storey} does not exist ({} storeys)", scene.display(), sc.storeys.len())))?;
            let agent = AgentConfig::default();
            let nav = NavGrid::for_storey(&sc, st, &agent);
            let labels = sc.label_table();
            let categories: Vec<String> = vocab.categories().iter().map(|c| c.name.clone()).collect();
            let mut present: Vec<String> = labels.iter().filter_map(|l| if let ovexp::vocab::Label::Category(k) = l { Some(categories[*k as usize].clone()) } else { None }).collect();
            present.sort();
            present.dedup();
            let starts = nav.start_cells();
            let first = *starts.first().ok_or_else(|| value_err(format!("{}: storey {storey} has no navigable floor", scene.display())))?;
            let (x, z) = nav.center(first);
            Ok(PySimulator { categories, labels, spans: ovexp::sim::sensor::SpanScene::from_scene(&sc), band: st.band, nav, camera, agent, pose: Pose { x, z, heading: 0.0 }, present })
        })
    }

    /// Category names in label order (`observe()["category"]` indexes them).
    #[getter]
    fn categories(&self) -> Vec<String> {
        self.categories.clone()
    }
    /// The categories with an instance in the scene.
    #[getter]
    fn present_categories(&self) -> Vec<String> {
        self.present.clone()
    }
    #[getter]
    fn pose(&self) -> (f32, f32, f32) {
        (self.pose.x, self.pose.z, self.pose.heading)
    }
    #[getter]
    fn feet(&self) -> f32 {
        self.nav.height_at(self.pose.x, self.pose.z)
    }
    #[getter]
    fn band(&self) -> (f32, Option<f32>) {
        (self.band.bottom, self.band.top)
    }
    #[getter]
    fn camera_json(&self) -> String {
        serde_json::to_string(&self.camera).expect("serialise")
    }

    /// Puts the agent on a seeded navigable start cell with a seeded heading.
    #[pyo3(signature = (seed=0))]
    fn reset(&mut self, seed: u64) -> PyResult<(f32, f32, f32)> {
        let starts = self.nav.start_cells();
        let h = ovexp::io::hash64(&seed.to_le_bytes());
        let c = starts[(h % starts.len() as u64) as usize];
        let (x, z) = self.nav.center(c);
        let heading = ovexp::sim::wrap_angle((h >> 32) as f32 / u32::MAX as f32 * std::f32::consts::TAU);
        self.pose = Pose { x, z, heading };
        Ok(self.pose())
    }

    /// Takes one action (`move_forward`, `turn_left`, `turn_right`, `stop`); returns whether the
    /// agent collided.
    fn step(&mut self, action: &str) -> PyResult<bool> {
        use ovexp::sim::Action;
        let a = match action {
            "move_forward" => Action::MoveForward,
            "turn_left" => Action::TurnLeft,
            "turn_right" => Action::TurnRight,
            "stop" => Action::Stop,
            other => return Err(value_err(format!("unknown action {other:?}: move_forward, turn_left, turn_right or stop"))),
        };
        guard(|| {
            let (pose, collided) = self.nav.step(self.pose, a, &self.agent);
            self.pose = pose;
            Ok(collided)
        })
    }

    /// The camera's frame: `depth` `(H, W)` float32 z-depth in metres (0 = no return) and
    /// `category` `(H, W)` int16 (index into `categories`, -1 = none).
    fn observe<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        guard(|| {
            let (w, h) = (self.camera.width, self.camera.height);
            let mut hits = Vec::new();
            let feet = self.feet();
            ovexp::sim::sensor::render(&self.spans, &self.camera, self.pose, feet, &mut hits);
            let mut depth = vec![0f32; w * h];
            let mut cat = vec![-1i16; w * h];
            for hit in &hits {
                depth[hit.pixel as usize] = hit.depth;
                if let Some(ovexp::vocab::Label::Category(k)) = self.labels.get(hit.id as usize) {
                    cat[hit.pixel as usize] = *k as i16;
                }
            }
            let d = PyDict::new(py);
            d.set_item("depth", arr2(py, depth, (h, w)))?;
            d.set_item("category", arr2(py, cat, (h, w)))?;
            d.set_item("pose", self.pose())?;
            d.set_item("feet", feet)?;
            Ok(d)
        })
    }
}

// ---------------------------------------------------------------------------------------------
// Files and fixtures

/// Every tensor of a safetensors file as a numpy array (F32, F64, U8, U16, U32, I32, I64),
/// and its metadata.
#[pyfunction]
fn read_safetensors<'py>(py: Python<'py>, path: PathBuf) -> PyResult<(Bound<'py, PyDict>, HashMap<String, String>)> {
    guard(|| {
        let bytes = ovexp::io::read(&path).map_err(py_err)?;
        let bad = |m: String| value_err(format!("{}: {m}", path.display()));
        let (_, meta) = safetensors::SafeTensors::read_metadata(&bytes).map_err(|e| bad(format!("not a safetensors file: {e}")))?;
        let st = safetensors::SafeTensors::deserialize(&bytes).map_err(|e| bad(format!("not a safetensors file: {e}")))?;
        let out = PyDict::new(py);
        for (name, t) in st.tensors() {
            let shape = t.shape().to_vec();
            let data = t.data();
            macro_rules! put {
                ($t:ty, $n:expr) => {{
                    let v: Vec<$t> = data.chunks_exact($n).map(|c| <$t>::from_le_bytes(c.try_into().expect("chunk size"))).collect();
                    let a = numpy::ndarray::ArrayD::from_shape_vec(numpy::ndarray::IxDyn(&shape), v).map_err(|e| bad(format!("tensor {name}: {e}")))?;
                    out.set_item(&name, a.into_pyarray(py))?;
                }};
            }
            match t.dtype() {
                safetensors::Dtype::F32 => put!(f32, 4),
                safetensors::Dtype::F64 => put!(f64, 8),
                safetensors::Dtype::U8 => put!(u8, 1),
                safetensors::Dtype::U16 => put!(u16, 2),
                safetensors::Dtype::U32 => put!(u32, 4),
                safetensors::Dtype::I32 => put!(i32, 4),
                safetensors::Dtype::I64 => put!(i64, 8),
                other => return Err(bad(format!("tensor {name} has dtype {other:?}, which this reader does not convert"))),
            }
        }
        Ok((out, meta.metadata().clone().unwrap_or_default()))
    })
}

/// Writes a seeded random checkpoint (`epoch-000.safetensors`, `config.json`, `table.bin` with
/// seeded unit vectors for `categories` + `other`) under `out`: what the parity tests load.
#[pyfunction]
#[pyo3(signature = (out, model_json, seed=0, categories=None))]
fn random_checkpoint(py: Python<'_>, out: PathBuf, model_json: &str, seed: u64, categories: Option<Vec<String>>) -> PyResult<String> {
    guard(|| {
        let cfg: ovexp::model::ModelConfig = serde_json::from_str(model_json).map_err(|e| value_err(format!("model config: {e}")))?;
        cfg.validate().map_err(py_err)?;
        check_bytes(&[cfg.embed_dim + 2, cfg.patch * cfg.patch, cfg.patch_dim], 4, "the patch embedding")?;
        check_bytes(&[(cfg.crop / cfg.patch).pow(2), cfg.patch_dim], 4, "the positional embedding")?;
        let categories = categories.unwrap_or_else(|| ["chair", "bed", "plant", "toilet", "tv_monitor", "sofa"].map(String::from).to_vec());
        let other = "other".to_string();
        let mut names = categories.clone();
        names.push(other.clone());
        let mut state = seed ^ 0x5EED_7AB1E;
        let mut vectors = Vec::with_capacity(names.len() * cfg.embed_dim);
        for _ in &names {
            let row: Vec<f32> = (0..cfg.embed_dim)
                .map(|_| {
                    state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    ((state >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
                })
                .collect();
            let norm = row.iter().map(|v| v * v).sum::<f32>().sqrt().max(1e-6);
            vectors.extend(row.iter().map(|v| v / norm));
        }
        let table = EmbeddingTable::new(names, vectors, cfg.embed_dim, "random-unit-vectors", "none", "{}", true, "ovexp.testing.random_checkpoint").map_err(value_err)?;
        std::fs::create_dir_all(&out).map_err(|e| py_err(Error::io(&out, e)))?;
        let out = std::fs::canonicalize(&out).map_err(|e| py_err(Error::io(&out, e)))?;
        let table_path = out.join("table.bin");
        table.save(&table_path).map_err(py_err)?;
        let device = burn::tensor::Device::flex();
        let model = py.detach(|| cfg.init_seeded(seed, &device));
        let ckpt = out.join("epoch-000.safetensors");
        ovexp::model::checkpoint::save(&model, &ckpt).map_err(py_err)?;
        let config = serde_json::json!({
            "model": cfg,
            "vocab": {"categories": categories, "other": other},
            "train": {"data": {"table": table_path.display().to_string()}},
            "note": format!("seeded random initialisation (seed {seed}) by ovexp.testing.random_checkpoint; not trained"),
        });
        ovexp::io::write_atomic(&out.join("config.json"), serde_json::to_string_pretty(&config).expect("serialise").as_bytes()).map_err(py_err)?;
        Ok(ckpt.display().to_string())
    })
}

/// Writes procedural house `index` of `seed` (HM3DSem format) under `out`; returns its folder.
#[pyfunction]
#[pyo3(signature = (out, seed=1, index=0))]
fn synth_house(py: Python<'_>, out: PathBuf, seed: u64, index: usize) -> PyResult<String> {
    guard(|| {
        let house = py.detach(|| ovexp::synth::generate(seed, index, ovexp::vocab::Vocabulary::embedded()));
        Ok(house.write(&out).map_err(py_err)?.display().to_string())
    })
}

/// Panics inside [`guard`]: the tests check that a panic reaches Python as a `RuntimeError`.
#[pyfunction]
fn _panic_for_tests() -> PyResult<()> {
    guard(|| -> PyResult<()> { panic!("deliberate panic for the boundary test") })
}

/// The library's version (`ovexp` crate).
#[pyfunction]
fn version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

#[pymodule]
fn _ovexp(m: &Bound<'_, PyModule>) -> PyResult<()> {
    ovexp::io::tune_allocator();
    m.add_class::<PyDataset>()?;
    m.add_class::<PyEmbeddingTable>()?;
    m.add_class::<PyVisionMap>()?;
    m.add_class::<PyPredictor>()?;
    m.add_class::<PySimulator>()?;
    m.add_class::<PyNavigator>()?;
    m.add_function(wrap_pyfunction!(language_map_coo, m)?)?;
    m.add_function(wrap_pyfunction!(coo_from_dense, m)?)?;
    m.add_function(wrap_pyfunction!(select_long_term_goal, m)?)?;
    m.add_function(wrap_pyfunction!(read_safetensors, m)?)?;
    m.add_function(wrap_pyfunction!(random_checkpoint, m)?)?;
    m.add_function(wrap_pyfunction!(synth_house, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_for_tests, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    Ok(())
}
