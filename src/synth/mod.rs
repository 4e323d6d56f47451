//! Procedural HM3DSem-style houses (the embedded default scene source), generator version
//! [`GENERATOR_VERSION`].
//!
//! A house is a single storey of at most 25 m across whose rooms are one HM3DSem scene's room mix
//! ([`floorplan::sample_mix`]), laid out in zones with doors by adjacency rules ([`floorplan`]), with
//! 2.5–3 m walls and furniture in functional groups ([`furnish`]) whose categories and counts per
//! room type are sampled from HM3DSem v0.2 region statistics (`datasets/vocab/room_object_stats.tsv`,
//! derived by `scripts/derive_vocab.py`), so co-occurrence is realistic. Each house is written in
//! HM3DSem format — `<split>/NNNNN-<id>/<id>.semantic.glb` (texture-encoded instance colours) and
//! `<id>.semantic.txt` — plus a `<id>.layout.json` sidecar, so the real reader ingests it.
//! The same seed gives byte-identical files.

pub mod floorplan;
pub mod furnish;
pub mod glb_writer;

use std::collections::{BTreeMap, HashSet};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::scene::{Aabb, SemanticEntry, SemanticTable};
use crate::vocab::{RoomType, Vocabulary};
use crate::{Error, Result};
use floorplan::{DOOR_HEIGHT, Plan, Rect, WALL_THICKNESS, make_plan};
use furnish::{Placement, Request, RoomSpace, shape_for};

/// Version of the house generator: 1 = BSP floor plans with independently scattered furniture;
/// 2 = HM3DSem room mixes, zoned plans with adjacency rules, furniture groups. Datasets record
/// it, and `generate` and `merge` refuse to mix houses of two versions.
pub const GENERATOR_VERSION: u32 = 2;

/// The embedded per-room-type statistics.
pub const ROOM_STATS_TSV: &str = include_str!("../../datasets/vocab/room_object_stats.tsv");

/// Names of the room types of the generated houses (HM3DSem's region types, [`RoomType::NAMES`]).
pub const ROOM_TYPES: [&str; 10] = RoomType::NAMES;

/// The six ObjectNav goal categories; every house holds each of them.
pub const OBJECTNAV_GOALS: [&str; 6] = ["chair", "sofa", "bed", "toilet", "plant", "tv_monitor"];

/// `ovexp-data synth` settings.
#[derive(Debug, Clone)]
pub struct SynthConfig {
    pub count: usize,
    pub seed: u64,
    pub out: PathBuf,
}

/// One row of the room statistics.
#[derive(Debug, Clone)]
pub struct RoomStat {
    pub category: String,
    pub p_present: f32,
    pub mean_count: f32,
}

/// Parsed room statistics: room type → categories.
pub fn room_stats() -> &'static BTreeMap<String, Vec<RoomStat>> {
    static S: OnceLock<BTreeMap<String, Vec<RoomStat>>> = OnceLock::new();
    S.get_or_init(|| parse_room_stats(ROOM_STATS_TSV).expect("embedded room statistics are valid (tested)"))
}

fn parse_room_stats(text: &str) -> std::result::Result<BTreeMap<String, Vec<RoomStat>>, String> {
    let mut out: BTreeMap<String, Vec<RoomStat>> = BTreeMap::new();
    for (i, line) in text.lines().enumerate() {
        if line.starts_with('#') || line.starts_with("room_type") || line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split('\t').collect();
        if f.len() != 6 {
            return Err(format!("line {}: expected 6 fields", i + 1));
        }
        let p: f32 = f[4].parse().map_err(|_| format!("line {}: bad p_present", i + 1))?;
        let m: f32 = f[5].parse().map_err(|_| format!("line {}: bad mean_count", i + 1))?;
        out.entry(f[0].to_string()).or_default().push(RoomStat { category: f[1].to_string(), p_present: p, mean_count: m });
    }
    Ok(out)
}

/// A room of a generated house.
#[derive(Debug, Clone, Serialize)]
pub struct RoomInfo {
    pub region: i32,
    pub room_type: String,
    pub rect: Rect,
}

/// An instance of a generated house.
#[derive(Debug, Clone, Serialize)]
pub struct InstanceInfo {
    pub id: u16,
    pub raw_name: String,
    /// Vocabulary category (or unseen-split category), `None` for structure and `other`.
    pub category: Option<String>,
    pub region: i32,
    pub color: String,
    /// World-frame bounds of the instance's geometry.
    pub bounds: Aabb,
    #[serde(skip)]
    pub boxes: Vec<Aabb>,
}

/// A generated house (the content of `<id>.layout.json`, plus its geometry).
#[derive(Debug, Clone, Serialize)]
pub struct House {
    /// [`GENERATOR_VERSION`] of the generator that made it.
    pub generator_version: u32,
    pub id: String,
    pub folder: String,
    pub split: String,
    pub seed: u64,
    pub index: usize,
    pub wall_height: f32,
    pub footprint: Rect,
    pub rooms: Vec<RoomInfo>,
    pub doors: Vec<floorplan::Door>,
    pub instances: Vec<InstanceInfo>,
}

/// Scene id of house `index` for `seed`: 11 characters like HM3D's (`TEEsavR23oF`).
pub fn house_id(seed: u64, index: usize) -> String {
    const A: &[u8] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789";
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_1D5u64.wrapping_mul(index as u64 + 1));
    (0..11).map(|_| A[rng.random_range(0..A.len())] as char).collect()
}

/// Split of house `index`: every fifth house is `val`, the others `train`.
pub fn house_split(index: usize) -> &'static str {
    if index % 5 == 4 { "val" } else { "train" }
}

/// Room count forced on a house (benchmarks, tests): the HM3DSem room mix closest to it.
#[derive(Debug, Clone, Copy)]
pub struct HouseSize {
    pub rooms: usize,
}

/// Generates house `index` of the set made with `seed`.
pub fn generate(seed: u64, index: usize, vocab: &Vocabulary) -> House {
    generate_sized(seed, index, vocab, None)
}

/// The floor plan of house `index` of the set made with `seed` (the rooms, their types and
/// doors of [`generate`]'s house, without its geometry and furniture).
pub fn plan_of(seed: u64, index: usize) -> Plan {
    planned(seed, index, None).1
}

/// The house's random stream after its plan was drawn, and the plan.
fn planned(seed: u64, index: usize, size: Option<HouseSize>) -> (ChaCha8Rng, Plan) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(index as u64));
    let mix = floorplan::sample_mix(&mut rng, size.map(|s| s.rooms));
    let plan = make_plan(&mut rng, &mix);
    (rng, plan)
}

/// [`generate`] with an optional forced room count.
pub fn generate_sized(seed: u64, index: usize, vocab: &Vocabulary, size: Option<HouseSize>) -> House {
    let (mut rng, plan) = planned(seed, index, size);
    let wall_height = rng.random_range(2.5..3.0f32);
    let types = plan.types.clone();
    let id = house_id(seed, index);
    let mut instances: Vec<InstanceInfo> = Vec::new();
    let mut colors = HashSet::new();
    // Structure: floors, ceilings, walls (split at openings), lintels as door frames.
    let t = WALL_THICKNESS / 2.0;
    for (r, rect) in plan.rooms.iter().enumerate() {
        add_instance(&mut instances, &mut colors, &mut rng, "floor", None, r, vec![Aabb { min: [rect.x0, -0.1, rect.z0], max: [rect.x1, 0.0, rect.z1] }]);
        add_instance(&mut instances, &mut colors, &mut rng, "ceiling", None, r, vec![Aabb { min: [rect.x0, wall_height, rect.z0], max: [rect.x1, wall_height + 0.1, rect.z1] }]);
    }
    for wall in &plan.walls {
        let mut cursor = wall.from - t;
        let mut pieces = Vec::new();
        for &(lo, hi) in &wall.openings {
            pieces.push((cursor, lo, 0.0, wall_height, "wall"));
            pieces.push((lo, hi, DOOR_HEIGHT, wall_height, "door frame"));
            cursor = hi;
        }
        pieces.push((cursor, wall.to + t, 0.0, wall_height, "wall"));
        for (a, b, y0, y1, raw) in pieces {
            if b - a < 1e-3 {
                continue;
            }
            let bx = if wall.along_x { Aabb { min: [a, y0, wall.at - t], max: [b, y1, wall.at + t] } } else { Aabb { min: [wall.at - t, y0, a], max: [wall.at + t, y1, b] } };
            add_instance(&mut instances, &mut colors, &mut rng, raw, None, wall.room, vec![bx]);
        }
    }
    // Contents.
    let wanted = choose_contents(&mut rng, &types, &plan, vocab);
    let room_doors: Vec<Vec<([f32; 2], f32)>> = (0..plan.rooms.len()).map(|r| plan.doors.iter().filter(|d| d.rooms.contains(&r)).map(|d| (d.center, d.width)).collect()).collect();
    let space = |r: usize| RoomSpace { interior: plan.rooms[r].shrink(t), height: wall_height, doors: &room_doors[r], kind: types[r] };
    for r in 0..plan.rooms.len() {
        let room = space(r);
        let mine: Vec<&(usize, String, String, String)> = wanted.iter().filter(|w| w.0 == r).collect();
        let requests: Vec<Request> = mine.iter().enumerate().map(|(i, (_, cat, _, mp))| Request { tag: i, name: cat.clone(), shape: shape_for(cat, mp) }).collect();
        for Placement { tag, boxes } in furnish::furnish(&mut rng, &room, &[], &requests) {
            let (_, cat, raw, _) = mine[tag];
            add_instance(&mut instances, &mut colors, &mut rng, raw, Some(cat.clone()), r, boxes);
        }
    }
    // A goal that did not fit where it was asked for goes to the room with the most free floor
    // that takes it.
    let free_floor = |r: usize| {
        let used: f32 = instances.iter().filter(|i| i.region == r as i32 && i.category.is_some() && i.bounds.min[1] <= 0.01).map(|i| i.bounds.floor_area()).sum();
        plan.rooms[r].area() - used
    };
    let mut by_area: Vec<usize> = (0..plan.rooms.len()).collect();
    by_area.sort_by(|&a, &b| free_floor(b).total_cmp(&free_floor(a)).then(a.cmp(&b)));
    for goal in OBJECTNAV_GOALS {
        if instances.iter().any(|i| i.category.as_deref() == Some(goal)) {
            continue;
        }
        let Some((_, c)) = vocab.find(goal) else { continue };
        let raw = c.raw_names.first().map(|r| r.0.clone()).unwrap_or_else(|| goal.to_string());
        let mp = c.mpcat40.clone();
        let mut try_room = |instances: &mut Vec<InstanceInfo>, rng: &mut ChaCha8Rng, r: usize, scale: f32| {
            let existing: Vec<Aabb> = instances.iter().filter(|i| i.region == r as i32 && i.category.is_some()).map(|i| i.bounds).collect();
            let mut shape = shape_for(goal, &mp);
            shape.size = shape.size.map(|v| v * scale);
            let placed = furnish::furnish(rng, &space(r), &existing, &[Request { tag: 0, name: goal.to_string(), shape }]).pop();
            placed.map(|p| add_instance(instances, &mut colors, rng, &raw, Some(goal.to_string()), r, p.boxes)).is_some()
        };
        let mut placed = [1.0f32, 0.85, 0.7, 0.6].iter().any(|&scale| by_area.iter().any(|&r| try_room(&mut instances, &mut rng, r, scale)));
        // Still no room for it (a small house packed full): take out the largest other piece of
        // floor furniture, with what stands on it, from the fullest room and try there again.
        for _ in 0..6 {
            if placed {
                break;
            }
            let removable = |i: &InstanceInfo| i.bounds.min[1] <= 0.01 && i.category.as_deref().is_some_and(|c| !OBJECTNAV_GOALS.contains(&c));
            let Some(r) = (0..plan.rooms.len()).max_by_key(|&r| instances.iter().filter(|i| i.region == r as i32 && removable(i)).count()) else { break };
            let Some(k) = (0..instances.len())
                .filter(|&k| instances[k].region == r as i32 && removable(&instances[k]))
                .max_by(|&a, &b| instances[a].bounds.floor_area().total_cmp(&instances[b].bounds.floor_area()))
            else {
                break;
            };
            let base = instances.remove(k).bounds;
            instances.retain(|i| {
                !(i.region == r as i32
                    && (i.bounds.min[1] - base.max[1]).abs() < 0.02
                    && i.bounds.min[0] >= base.min[0] - 1e-3
                    && i.bounds.max[0] <= base.max[0] + 1e-3
                    && i.bounds.min[2] >= base.min[2] - 1e-3
                    && i.bounds.max[2] <= base.max[2] + 1e-3)
            });
            placed = [1.0f32, 0.7].iter().any(|&scale| try_room(&mut instances, &mut rng, r, scale));
        }
    }
    for (i, inst) in instances.iter_mut().enumerate() {
        inst.id = i as u16 + 1;
    }
    House {
        generator_version: GENERATOR_VERSION,
        folder: format!("{index:05}-{id}"),
        split: house_split(index).to_string(),
        id,
        seed,
        index,
        wall_height,
        footprint: plan.footprint,
        rooms: plan.rooms.iter().enumerate().map(|(i, r)| RoomInfo { region: i as i32, room_type: types[i].as_str().to_string(), rect: *r }).collect(),
        doors: plan.doors,
        instances,
    }
}

fn add_instance(instances: &mut Vec<InstanceInfo>, colors: &mut HashSet<u32>, rng: &mut ChaCha8Rng, raw: &str, category: Option<String>, region: usize, boxes: Vec<Aabb>) {
    let color = loop {
        let c = rng.random_range(1..0x100_0000u32);
        if colors.insert(c) {
            break c;
        }
    };
    let bounds = union(&boxes);
    instances.push(InstanceInfo { id: instances.len() as u16 + 1, raw_name: raw.to_string(), category, region: region as i32, color: format!("{color:06X}"), bounds, boxes });
}

fn union(boxes: &[Aabb]) -> Aabb {
    let mut u = boxes[0];
    for b in &boxes[1..] {
        for k in 0..3 {
            u.min[k] = u.min[k].min(b.min[k]);
            u.max[k] = u.max[k].max(b.max[k]);
        }
    }
    u
}

/// Chooses (room, category, raw name, mpcat40) for every object to place.
fn choose_contents(rng: &mut ChaCha8Rng, types: &[RoomType], plan: &Plan, vocab: &Vocabulary) -> Vec<(usize, String, String, String)> {
    let stats = room_stats();
    let mut out = Vec::new();
    let pick_raw = |rng: &mut ChaCha8Rng, cat: &str| -> Option<(String, String)> {
        let (_, c) = vocab.find(cat)?;
        let total: u64 = c.raw_names.iter().map(|r| r.1.max(1)).sum();
        let mut x = rng.random_range(0..total.max(1));
        let raw = c.raw_names.iter().find(|r| {
            let w = r.1.max(1);
            if x < w {
                true
            } else {
                x -= w;
                false
            }
        });
        Some((raw.map(|r| r.0.clone()).unwrap_or_else(|| c.name.clone()), c.mpcat40.clone()))
    };
    for (r, ty) in types.iter().enumerate() {
        let area = plan.rooms[r].area();
        let Some(list) = stats.get(ty.as_str()) else { continue };
        for st in list {
            if !rng.random_bool(st.p_present.clamp(0.0, 1.0) as f64) {
                continue;
            }
            let Some((raw, mp)) = pick_raw(rng, &st.category) else { continue };
            let shape = shape_for(&st.category, &mp);
            let big = shape.size[0] * shape.size[1] > 0.5;
            let cap = if big { 2 } else { (area / 3.0).clamp(2.0, 6.0) as usize };
            let mut n = 1;
            let cont = 1.0 - 1.0 / st.mean_count.max(1.0);
            while n < cap && rng.random_bool(cont.clamp(0.0, 0.95) as f64) {
                n += 1;
            }
            for k in 0..n {
                let raw_k = if k == 0 { raw.clone() } else { pick_raw(rng, &st.category).map(|x| x.0).unwrap_or_else(|| raw.clone()) };
                out.push((r, st.category.clone(), raw_k, mp.clone()));
            }
        }
    }
    // A dining room has its table and at least two chairs (the group the furnisher sets around it).
    for (r, ty) in types.iter().enumerate() {
        if *ty != RoomType::DiningRoom {
            continue;
        }
        for (cat, need) in [("table", 1), ("chair", 2)] {
            let have = out.iter().filter(|o| o.0 == r && o.1 == cat).count();
            for _ in have..need {
                if let Some((raw, mp)) = pick_raw(rng, cat) {
                    out.push((r, cat.to_string(), raw, mp));
                }
            }
        }
    }
    // Every house holds the six ObjectNav goals, in a room where they belong.
    use RoomType::{Bathroom, Bedroom, DiningRoom, Hallway, Kitchen, LivingRoom, Office, RecRoom};
    let home: [(&str, &[RoomType]); 6] = [
        ("bed", &[Bedroom]),
        ("toilet", &[Bathroom]),
        ("sofa", &[LivingRoom, RecRoom, Office, Bedroom]),
        ("tv_monitor", &[LivingRoom, RecRoom, Bedroom, Office]),
        ("chair", &[DiningRoom, Kitchen, Office, Bedroom]),
        ("plant", &[LivingRoom, RecRoom, Office, Hallway, Bedroom]),
    ];
    for (goal, room_types) in home {
        if out.iter().any(|o| o.1 == goal) {
            continue;
        }
        let r = room_types.iter().find_map(|want| types.iter().position(|t| t == want)).unwrap_or(0);
        if let Some((raw, mp)) = pick_raw(rng, goal) {
            out.push((r, goal.to_string(), raw, mp));
        }
    }
    // Several copies first in the request list so big furniture gets space before small items.
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

impl House {
    /// The `semantic.txt` table of this house.
    pub fn semantic_table(&self) -> SemanticTable {
        SemanticTable::from_entries(self.instances.iter().map(|i| SemanticEntry {
            id: i.id,
            color: u32::from_str_radix(&i.color, 16).expect("colours are generated as 6 hex digits"),
            raw_name: i.raw_name.clone(),
            region: i.region,
        }))
    }

    /// GLB bytes of this house (one node per room).
    pub fn glb_bytes(&self) -> Vec<u8> {
        let names: Vec<String> = self.rooms.iter().map(|r| format!("region_{}_{}", r.region, r.room_type)).collect();
        let offsets: Vec<[f32; 3]> = self.rooms.iter().map(|r| [0.5 * (r.rect.x0 + r.rect.x1), 0.0, 0.5 * (r.rect.z0 + r.rect.z1)]).collect();
        let parts: Vec<glb_writer::Part> = self
            .instances
            .iter()
            .map(|i| glb_writer::Part { node: i.region as usize, color: u32::from_str_radix(&i.color, 16).expect("colours are 6 hex digits"), boxes: &i.boxes })
            .collect();
        glb_writer::write_glb(&names, &offsets, &parts)
    }

    /// Folder of this house under a dataset root: `<root>/<split>/<NNNNN-id>`.
    pub fn dir(&self, root: &Path) -> PathBuf {
        root.join(&self.split).join(&self.folder)
    }

    /// Writes the house's three files under `root` (atomically, each).
    pub fn write(&self, root: &Path) -> Result<PathBuf> {
        let dir = self.dir(root);
        crate::io::write_atomic(&dir.join(format!("{}.semantic.glb", self.id)), &self.glb_bytes())?;
        crate::io::write_atomic(&dir.join(format!("{}.semantic.txt", self.id)), self.semantic_table().to_text().as_bytes())?;
        let layout = serde_json::to_vec_pretty(self).map_err(|e| Error::format(&dir, e.to_string()))?;
        crate::io::write_atomic(&dir.join(format!("{}.layout.json", self.id)), &layout)?;
        Ok(dir)
    }

    /// Number of distinct categories (training or unseen) among the instances.
    pub fn categories(&self) -> HashSet<&str> {
        self.instances.iter().filter_map(|i| i.category.as_deref()).collect()
    }
}

/// Summary of a `synth` run.
#[derive(Debug, Clone, Default)]
pub struct SynthSummary {
    pub houses: usize,
    pub instances: usize,
    pub categories: usize,
    pub bytes: u64,
}

/// `ovexp-data synth`: generates `count` houses in parallel and writes them under `out`.
pub fn run(cfg: &SynthConfig, vocab: &Vocabulary) -> Result<SynthSummary> {
    use rayon::prelude::*;
    if cfg.count == 0 {
        return Err(Error::Config("--count must be at least 1".into()));
    }
    let results: Vec<Result<(usize, HashSet<String>, u64)>> = (0..cfg.count)
        .into_par_iter()
        .map(|i| {
            let h = generate(cfg.seed, i, vocab);
            let dir = h.write(&cfg.out)?;
            let bytes = std::fs::read_dir(&dir).map_err(|e| Error::io(&dir, e))?.filter_map(|e| e.ok()?.metadata().ok()).map(|m| m.len()).sum();
            Ok((h.instances.len(), h.categories().into_iter().map(String::from).collect(), bytes))
        })
        .collect();
    let mut s = SynthSummary::default();
    let mut cats = HashSet::new();
    for r in results {
        let (n, c, b) = r?;
        s.houses += 1;
        s.instances += n;
        s.bytes += b;
        cats.extend(c);
    }
    s.categories = cats.len();
    Ok(s)
}

#[cfg(test)]
mod tests {
    /// The bytes of every file of a small house set, hashed: a refactor of the generator (the
    /// floor plan's steps, the room types) must leave every house as it was. A deliberate change
    /// of the houses bumps [`GENERATOR_VERSION`] and this hash together.
    #[test]
    fn a_house_set_is_byte_for_byte_what_the_generator_made_before() {
        let dir = tempfile::tempdir().unwrap();
        run(&SynthConfig { count: 6, seed: 3, out: dir.path().to_path_buf() }, Vocabulary::embedded()).unwrap();
        let mut files = Vec::new();
        let mut stack = vec![dir.path().to_path_buf()];
        while let Some(d) = stack.pop() {
            for e in std::fs::read_dir(&d).unwrap() {
                let p = e.unwrap().path();
                if p.is_dir() {
                    stack.push(p);
                } else {
                    files.push(p);
                }
            }
        }
        files.sort();
        let mut all = Vec::new();
        for f in &files {
            all.extend_from_slice(f.strip_prefix(dir.path()).unwrap().to_string_lossy().as_bytes());
            all.extend_from_slice(&std::fs::read(f).unwrap());
        }
        assert_eq!((files.len(), format!("{:016x}", crate::io::hash64(&all))), (18, "55794f9e4fb6c197".to_string()), "generator version {GENERATOR_VERSION}");
    }

    use super::*;

    #[test]
    fn room_stats_parse_and_cover_every_room_type() {
        let s = room_stats();
        for ty in ROOM_TYPES {
            assert!(s.get(ty).map(|v| !v.is_empty()).unwrap_or(false), "{ty}");
        }
        let v = Vocabulary::embedded();
        for list in s.values() {
            for st in list {
                assert!(v.find(&st.category).is_some(), "{} is not a vocabulary category", st.category);
            }
        }
        assert!(parse_room_stats("a\tb\tc\n").is_err());
    }

    #[test]
    fn houses_have_goals_realistic_sizes_and_many_categories() {
        let v = Vocabulary::embedded();
        let mut all = HashSet::new();
        for i in 0..6 {
            let h = generate(3, i, v);
            let w = h.footprint.width().max(h.footprint.depth());
            assert!((4.0..=floorplan::MAX_EXTENT).contains(&w), "{w}");
            assert!((2..=30).contains(&h.rooms.len()));
            assert!((2.5..=3.0).contains(&h.wall_height));
            let cats = h.categories();
            for g in ["chair", "bed", "plant", "toilet", "tv_monitor", "sofa"] {
                assert!(cats.contains(g), "house {i} lacks {g}");
            }
            for inst in &h.instances {
                if inst.category.as_deref() == Some("tv_monitor") && inst.bounds.extent()[1] > 0.3 && inst.bounds.min[1] > 0.5 {
                    let c = 0.5 * (inst.bounds.min[1] + inst.bounds.max[1]);
                    assert!((0.9..1.5).contains(&c), "wall tv centred at {c}");
                }
                if inst.category.as_deref() == Some("bed") {
                    assert!((0.4..0.7).contains(&inst.bounds.max[1]), "bed height {}", inst.bounds.max[1]);
                }
            }
            all.extend(cats.into_iter().map(String::from));
        }
        assert!(all.len() >= 60, "only {} categories over 6 houses", all.len());
    }

    #[test]
    fn floor_furniture_does_not_overlap_and_goals_are_present_over_many_seeds() {
        let v = Vocabulary::embedded();
        for i in 0..60 {
            let h = generate(11, i, v);
            let cats = h.categories();
            for g in OBJECTNAV_GOALS {
                assert!(cats.contains(g), "house {i} lacks {g}");
            }
            assert_no_floor_overlap(&h);
        }
        let big = generate_sized(1, 0, v, Some(HouseSize { rooms: 14 }));
        assert!(big.rooms.len() >= 14, "{} rooms", big.rooms.len());
        assert_no_floor_overlap(&big);
    }

    fn assert_no_floor_overlap(h: &House) {
        let floor: Vec<&InstanceInfo> = h.instances.iter().filter(|i| i.category.is_some() && i.bounds.min[1] <= 0.01).collect();
        for (a, x) in floor.iter().enumerate() {
            for y in &floor[a + 1..] {
                let sep = (0..3).any(|k| x.bounds.max[k] <= y.bounds.min[k] + 1e-4 || y.bounds.max[k] <= x.bounds.min[k] + 1e-4);
                assert!(sep, "{}: {} and {} overlap", h.id, x.raw_name, y.raw_name);
            }
        }
    }

    #[test]
    fn furniture_groups_are_present_where_the_room_type_calls_for_them() {
        let v = Vocabulary::embedded();
        let (mut dining, mut beds_with_ns, mut ns_near, mut pillows, mut on_bed) = (0, 0, 0, 0, 0);
        for i in 0..60 {
            let h = generate(17, i, v);
            let of = |r: i32, c: &str| -> Vec<&InstanceInfo> { h.instances.iter().filter(|x| x.region == r && x.category.as_deref() == Some(c)).collect() };
            for room in &h.rooms {
                let r = room.region;
                if room.room_type == "dining_room" {
                    dining += 1;
                    let chairs = of(r, "chair");
                    let grouped = of(r, "table").iter().any(|t| chairs.iter().filter(|c| t.bounds.floor_gap(&c.bounds) <= 1.0).count() >= 2);
                    assert!(grouped, "house {i} ({}): dining room {r} has no table with two chairs within 1 m", h.id);
                }
                for bed in of(r, "bed") {
                    let ns = of(r, "nightstand");
                    if !ns.is_empty() {
                        beds_with_ns += 1;
                        ns_near += ns.iter().any(|n| bed.bounds.floor_gap(&n.bounds) <= 0.5) as usize;
                    }
                    for p in of(r, "pillow") {
                        pillows += 1;
                        on_bed += (bed.bounds.floor_gap(&p.bounds) == 0.0 && (p.bounds.min[1] - bed.bounds.max[1]).abs() < 0.05) as usize;
                    }
                }
            }
        }
        assert!(dining >= 3, "only {dining} dining rooms in 60 houses");
        assert!(ns_near * 10 >= beds_with_ns * 8, "{ns_near} of {beds_with_ns} beds have their nightstand beside them");
        assert!(on_bed * 10 >= pillows * 6, "{on_bed} of {pillows} bedroom pillows lie on a bed");
    }

    #[test]
    fn same_seed_gives_identical_bytes() {
        let v = Vocabulary::embedded();
        let a = generate(5, 1, v);
        let b = generate(5, 1, v);
        assert_eq!(a.glb_bytes(), b.glb_bytes());
        assert_eq!(a.semantic_table().to_text(), b.semantic_table().to_text());
        assert_ne!(generate(6, 1, v).glb_bytes(), a.glb_bytes());
    }
}
