//! Room oracles: what knowing the rooms is worth to Eq. 6 — a diagnostic ceiling, not a policy
//! an agent could run. They read a procedural house's `<id>.layout.json` (room type per region)
//! and the scene's floor voxels (region per cell), and predict for every cell the chance that a
//! room of its type holds the goal, `p(g | type)` from the room statistics the houses are drawn
//! from ([`CooccurrencePrior::presence`]).
//!
//! - [`RoomKnowledge::All`]: every room's type is known, unexplored rooms included, and cells
//!   outside the house get 0 (the footprint is known too).
//! - [`RoomKnowledge::Entered`]: only rooms with at least [`ENTERED_M2`] of explored floor on
//!   the input map are known (about what a perfect room classifier could tell from the map);
//!   every other cell, inside the house or not, gets the mean `p(g | type)` over room types.
//!
//! Scored offline like any method (`ovexp-eval checkpoints --room-oracle`), they say whether a
//! predictor that inferred the rooms could reach a hit rate, before a model is trained for it.

use std::collections::{HashMap, HashSet};

use super::prior::CooccurrencePrior;
use crate::Result;
use crate::mapping::CategoricalMap;
pub use crate::scene::regions::read_room_types;
use crate::scene::{RegionGrid, Scene};

/// Explored floor (m²) that makes a room count as entered for [`RoomKnowledge::Entered`]:
/// enough to have seen some of its furniture. Fixed before any measurement.
pub const ENTERED_M2: f32 = 1.0;

/// Which rooms the oracle knows the type of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RoomKnowledge {
    All,
    Entered,
}

impl RoomKnowledge {
    /// The method's row name in the eval table.
    pub fn method_name(self) -> &'static str {
        match self {
            RoomKnowledge::All => "room_oracle_all",
            RoomKnowledge::Entered => "room_oracle_entered",
        }
    }
}

/// What a room oracle knows of one house: its room type by region and its floor columns
/// `(x, z, region)` in world metres ([`RegionGrid::columns`]).
pub struct House {
    pub types: HashMap<i32, String>,
    pub columns: Vec<(f32, f32, i32)>,
}

impl House {
    /// The oracle's view of `scene` with room types `types` ([`read_room_types`]).
    pub fn new(scene: &Scene, types: HashMap<i32, String>) -> Self {
        House { types, columns: RegionGrid::of(scene).columns() }
    }
}

/// A room oracle's goal input for goal `goal` (what a goal embedding is to a checkpoint):
/// `[fallback, x, z, region, p, x, z, region, p, …]` — for every floor column of `house` its
/// world position, region and `p(goal | type)` of its room, and first the probability of cells
/// the oracle knows nothing about (`knowledge`: 0 for `All`, the mean presence for `Entered`).
pub fn goal_input(prior: &CooccurrencePrior, goal: &str, house: &House, knowledge: RoomKnowledge) -> Result<Vec<f32>> {
    let mut by_region: HashMap<i32, f32> = HashMap::new();
    for (&r, t) in &house.types {
        by_region.insert(r, prior.presence(t, goal)?);
    }
    let fallback = match knowledge {
        RoomKnowledge::All => 0.0,
        RoomKnowledge::Entered => prior.mean_presence(goal)?,
    };
    let mut out = Vec::with_capacity(1 + 4 * house.columns.len());
    out.push(fallback);
    for &(x, z, r) in &house.columns {
        out.extend([x, z, r as f32, by_region.get(&r).copied().unwrap_or(fallback)]);
    }
    Ok(out)
}

/// The room oracle's goal probabilities over the map (`M × M`) of input `map` from its goal
/// input ([`goal_input`]): each cell takes `p(goal | type)` of its room if `knowledge` admits
/// the room (see the module docs), else the fallback.
pub fn probabilities(map: &CategoricalMap, input: &[f32], knowledge: RoomKnowledge) -> Vec<f32> {
    let Some((&fallback, columns)) = input.split_first() else {
        return vec![0.0; map.frame.size * map.frame.size];
    };
    let mut out = vec![fallback; map.frame.size * map.frame.size];
    let cells: Vec<(usize, i32, f32)> = columns.chunks_exact(4).filter_map(|c| map.frame.cell_of(c[0], c[1]).map(|cell| (cell as usize, c[2] as i32, c[3]))).collect();
    let known: HashSet<i32> = match knowledge {
        RoomKnowledge::All => cells.iter().map(|c| c.1).collect(),
        RoomKnowledge::Entered => {
            // explored floor per region, each (map cell, region) counted once
            let cell_area = map.frame.cell * map.frame.cell;
            let mut counted = HashSet::new();
            let mut area: HashMap<i32, f32> = HashMap::new();
            for &(c, r, _) in &cells {
                if map.explored[c] > 0 && counted.insert((c, r)) {
                    *area.entry(r).or_default() += cell_area;
                }
            }
            area.into_iter().filter(|&(_, a)| a >= ENTERED_M2).map(|(r, _)| r).collect()
        }
    };
    for &(cell, r, p) in &cells {
        if known.contains(&r) {
            out[cell] = p;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mapping::MapFrame;
    use crate::vocab::Vocabulary;

    fn prior() -> CooccurrencePrior {
        let v = Vocabulary::embedded();
        let cats: Vec<String> = v.categories().iter().map(|c| c.name.clone()).collect();
        CooccurrencePrior::from_room_stats(v, &cats, Default::default())
    }

    /// Two rooms side by side, a bathroom (region 0, left half: x < 0) and a bedroom (region 1,
    /// right half) on a 10 m map of 0.25 m cells; the agent has explored the left half only.
    fn two_rooms() -> (HashMap<i32, String>, Vec<(f32, f32, i32)>, CategoricalMap) {
        let m = 40;
        let frame = MapFrame { center_x: 0.0, center_z: 0.0, size: m, cell: 0.25 };
        let mut columns = Vec::new();
        for r in 0..m {
            for c in 0..m {
                let (x, z) = ((c as f32 + 0.5) * 0.25 - 5.0, (r as f32 + 0.5) * 0.25 - 5.0);
                columns.push((x, z, if x < 0.0 { 0 } else { 1 }));
            }
        }
        let mut map = CategoricalMap::new(frame, Vocabulary::embedded().categories().len());
        for (i, e) in map.explored.iter_mut().enumerate() {
            *e = if i % m < m / 2 { 255 } else { 0 };
        }
        (HashMap::from([(0, "bathroom".to_string()), (1, "bedroom".to_string())]), columns, map)
    }

    fn oracle(goal: &str, columns: &[(f32, f32, i32)], knowledge: RoomKnowledge) -> Vec<f32> {
        let (types, _, map) = two_rooms();
        let house = House { types, columns: columns.to_vec() };
        probabilities(&map, &goal_input(&prior(), goal, &house, knowledge).unwrap(), knowledge)
    }

    #[test]
    fn knowing_all_rooms_ranks_a_toilet_in_the_bathroom_and_a_bed_in_the_bedroom() {
        let p = prior();
        let (_, columns, _) = two_rooms();
        let toilet = oracle("toilet", &columns, RoomKnowledge::All);
        let bed = oracle("bed", &columns, RoomKnowledge::All);
        let (left, right) = (0, 39);
        assert!(toilet[left] > 3.0 * toilet[right], "{} {}", toilet[left], toilet[right]);
        assert!(bed[right] > 3.0 * bed[left], "{} {}", bed[right], bed[left]);
        assert!((toilet[left] - p.presence("bathroom", "toilet").unwrap()).abs() < 1e-6);
    }

    #[test]
    fn an_unentered_room_gets_the_mean_presence_not_its_type() {
        let p = prior();
        let (_, columns, _) = two_rooms();
        let bed = oracle("bed", &columns, RoomKnowledge::Entered);
        let mean = p.mean_presence("bed").unwrap();
        assert!((bed[39] - mean).abs() < 1e-6, "{} {mean}", bed[39]);
        assert!((bed[0] - p.presence("bathroom", "bed").unwrap()).abs() < 1e-6);
        // cells outside every room are not given away either
        let inside: Vec<_> = columns.iter().copied().filter(|c| c.0 > -4.5).collect();
        assert!((oracle("bed", &inside, RoomKnowledge::Entered)[0] - mean).abs() < 1e-6);
        assert_eq!(oracle("bed", &inside, RoomKnowledge::All)[0], 0.0);
    }

    #[test]
    fn a_procedural_house_folder_gives_its_room_types_and_others_none() {
        let v = Vocabulary::embedded();
        let house = crate::synth::generate(7, 0, v);
        let dir = tempfile::tempdir().unwrap();
        let scene_dir = house.write(dir.path()).unwrap();
        let types = read_room_types(&scene_dir).unwrap().expect("a procedural house has a layout");
        assert_eq!(types.len(), house.rooms.len());
        for room in &house.rooms {
            assert_eq!(types[&room.region], room.room_type);
        }
        assert!(read_room_types(dir.path()).unwrap().is_none(), "no layout in the parent folder");
    }
}
