//! Room oracles: what knowing the rooms is worth to Eq. 6 — a diagnostic ceiling, not a policy
//! an agent could run. They read a procedural house's `<id>.layout.json` (room type per region,
//! doors) and the scene's floor voxels (region per cell), and predict for every cell the chance
//! that a room of its type holds the goal, `p(g | type)` from the room statistics the houses are
//! drawn from ([`CooccurrencePrior::presence`]).
//!
//! - [`RoomKnowledge::All`]: every room's type is known, unexplored rooms included, and cells
//!   outside the house get 0 (the footprint is known too).
//! - [`RoomKnowledge::Entered`]: only rooms with at least [`ENTERED_M2`] of explored floor on
//!   the input map are known (about what a perfect room classifier could tell from the map);
//!   every other cell, inside the house or not, gets the mean `p(g | type)` over room types.
//! - [`RoomKnowledge::Doors`]: what `Entered` knows, plus the door graph. A room not entered
//!   that a door joins to entered rooms gets the goal's expected presence given what lies
//!   behind doors of their types, `Σ_t P(t | neighbour's type) p(g | t)` ([`DoorStats`], the
//!   mean over its entered neighbours); every other cell gets `Entered`'s fallback. Against
//!   `Entered` it measures what reasoning one door beyond the frontier can give.
//!
//! Scored offline like any method (`ovexp-eval study` with the `room_oracle_*` methods, e.g.
//! `docs/studies/room-oracle.toml`), they say whether a predictor that inferred the rooms could
//! reach a hit rate, before a model is trained for it.

use std::collections::{BTreeMap, HashMap, HashSet};

use super::prior::CooccurrencePrior;
use crate::Result;
use crate::mapping::CategoricalMap;
pub use crate::scene::regions::{read_room_layout, read_room_types};
use crate::scene::{RegionGrid, RoomLayout, Scene};

/// Explored floor (m²) that makes a room count as entered for [`RoomKnowledge::Entered`]:
/// enough to have seen some of its furniture. Fixed before any measurement.
pub const ENTERED_M2: f32 = 1.0;

/// Which rooms the oracle knows the type of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RoomKnowledge {
    All,
    Entered,
    Doors,
}

impl RoomKnowledge {
    /// Every oracle, in the eval table's order.
    pub const EVERY: [RoomKnowledge; 3] = [RoomKnowledge::All, RoomKnowledge::Entered, RoomKnowledge::Doors];

    /// The method's row name in the eval table.
    pub fn method_name(self) -> &'static str {
        match self {
            RoomKnowledge::All => "room_oracle_all",
            RoomKnowledge::Entered => "room_oracle_entered",
            RoomKnowledge::Doors => "room_oracle_doors",
        }
    }
}

/// Seed of the generator plans [`DoorStats::from_generator`] counts (no dataset uses it).
pub const DOOR_STATS_SEED: u64 = 0xD0025;
/// How many generator plans [`DoorStats::from_generator`] counts.
pub const DOOR_STATS_HOUSES: usize = 2000;

/// `P(type of the room behind a door | the room's own type)`, over door-joined room pairs, each
/// door counted both ways.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct DoorStats {
    behind: BTreeMap<String, Vec<(String, f32)>>,
}

impl DoorStats {
    /// The statistics of `pairs` (own type, type behind the door).
    pub fn from_pairs<'a>(pairs: impl IntoIterator<Item = (&'a str, &'a str)>) -> Self {
        let mut counts: BTreeMap<String, BTreeMap<String, u32>> = BTreeMap::new();
        for (own, other) in pairs {
            *counts.entry(own.to_string()).or_default().entry(other.to_string()).or_default() += 1;
        }
        let behind = counts
            .into_iter()
            .map(|(own, c)| {
                let n: u32 = c.values().sum();
                (own, c.into_iter().map(|(t, k)| (t, k as f32 / n as f32)).collect())
            })
            .collect();
        DoorStats { behind }
    }

    /// The statistics of `houses` floor plans of the house generator ([`crate::synth::plan_of`]
    /// of seed `seed`): what the procedural houses are drawn from, as the room statistics are.
    pub fn from_generator(houses: usize, seed: u64) -> Self {
        let plans: Vec<_> = (0..houses).map(|i| crate::synth::plan_of(seed, i)).collect();
        DoorStats::from_pairs(plans.iter().flat_map(|p| {
            let ty = |r: usize| p.types[r].as_str();
            p.doors.iter().flat_map(move |d| [(ty(d.rooms[0]), ty(d.rooms[1])), (ty(d.rooms[1]), ty(d.rooms[0]))])
        }))
    }

    /// The distribution of the type behind a door of a room of type `own` (`None`: never seen).
    pub fn behind(&self, own: &str) -> Option<&[(String, f32)]> {
        self.behind.get(own).map(Vec::as_slice)
    }
}

/// What a room oracle knows of one house: its room layout and its floor columns
/// `(x, z, region)` in world metres ([`RegionGrid::columns`]).
pub struct House {
    pub layout: RoomLayout,
    pub columns: Vec<(f32, f32, i32)>,
}

impl House {
    /// The oracle's view of `scene` with room layout `layout` ([`read_room_layout`]).
    pub fn new(scene: &Scene, layout: RoomLayout) -> Self {
        House { layout, columns: RegionGrid::of(scene).columns() }
    }
}

/// A room oracle's goal input for goal `goal` (what a goal embedding is to a checkpoint):
/// `[fallback, n, x, z, region, p, … (n columns), region, neighbour, q, …]` — first the
/// probability of cells the oracle knows nothing about (`knowledge`: 0 for `All`, the mean
/// presence otherwise), then for every floor column of `house` its world position, region and
/// `p(goal | type)` of its room, and for `Doors` every door both ways: the goal's expected
/// presence `q` in `region` given the type of `neighbour` ([`DoorStats`]).
pub fn goal_input(prior: &CooccurrencePrior, doors: &DoorStats, goal: &str, house: &House, knowledge: RoomKnowledge) -> Result<Vec<f32>> {
    let types = &house.layout.types;
    let mut by_region: HashMap<i32, f32> = HashMap::new();
    for (&r, t) in types {
        by_region.insert(r, prior.presence(t, goal)?);
    }
    let fallback = match knowledge {
        RoomKnowledge::All => 0.0,
        RoomKnowledge::Entered | RoomKnowledge::Doors => prior.mean_presence(goal)?,
    };
    let mut out = Vec::with_capacity(2 + 4 * house.columns.len());
    out.extend([fallback, house.columns.len() as f32]);
    for &(x, z, r) in &house.columns {
        out.extend([x, z, r as f32, by_region.get(&r).copied().unwrap_or(fallback)]);
    }
    if knowledge == RoomKnowledge::Doors {
        for &[a, b] in &house.layout.doors {
            for (room, neighbour) in [(a, b), (b, a)] {
                let Some(behind) = types.get(&neighbour).and_then(|t| doors.behind(t)) else { continue };
                let mut q = 0.0;
                for (t, pt) in behind {
                    q += pt * prior.presence(t, goal)?;
                }
                out.extend([room as f32, neighbour as f32, q]);
            }
        }
    }
    Ok(out)
}

/// The room oracle's goal probabilities over the map (`M × M`) of input `map` from its goal
/// input ([`goal_input`]): each cell takes `p(goal | type)` of its room if `knowledge` admits
/// the room, for `Doors` an unentered room next to entered ones the mean of their `q`, and
/// otherwise the fallback (see the module docs).
pub fn probabilities(map: &CategoricalMap, input: &[f32], knowledge: RoomKnowledge) -> Vec<f32> {
    let (fallback, n) = match input {
        [f, n, ..] => (*f, *n as usize),
        _ => return vec![0.0; map.frame.size * map.frame.size],
    };
    let (columns, door_terms) = input[2..].split_at((4 * n).min(input.len() - 2));
    let mut out = vec![fallback; map.frame.size * map.frame.size];
    let cells: Vec<(usize, i32, f32)> = columns.chunks_exact(4).filter_map(|c| map.frame.cell_of(c[0], c[1]).map(|cell| (cell as usize, c[2] as i32, c[3]))).collect();
    let known: HashSet<i32> = match knowledge {
        RoomKnowledge::All => cells.iter().map(|c| c.1).collect(),
        RoomKnowledge::Entered | RoomKnowledge::Doors => {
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
    // unentered rooms behind a door of an entered room: the mean q over those doors
    let mut beyond: HashMap<i32, (f32, u32)> = HashMap::new();
    for t in door_terms.chunks_exact(3) {
        let (room, neighbour) = (t[0] as i32, t[1] as i32);
        if !known.contains(&room) && known.contains(&neighbour) {
            let e = beyond.entry(room).or_default();
            e.0 += t[2];
            e.1 += 1;
        }
    }
    for &(cell, r, p) in &cells {
        if known.contains(&r) {
            out[cell] = p;
        } else if let Some(&(sum, k)) = beyond.get(&r) {
            out[cell] = sum / k as f32;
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
        let house = House { layout: RoomLayout { types, doors: vec![[0, 1]] }, columns: columns.to_vec() };
        probabilities(&map, &goal_input(&prior(), &DoorStats::default(), goal, &house, knowledge).unwrap(), knowledge)
    }

    /// Three rooms in a row on a 12 m map of 0.25 m cells, a bathroom (region 0, x < -2), a
    /// bedroom (1) and a kitchen (2, x ≥ 2), doors bathroom–bedroom and bedroom–kitchen; the
    /// agent has explored the bathroom only.
    fn three_rooms_in_a_row() -> (House, CategoricalMap) {
        let m = 48;
        let frame = MapFrame { center_x: 0.0, center_z: 0.0, size: m, cell: 0.25 };
        let region = |x: f32| {
            if x < -2.0 {
                0
            } else if x < 2.0 {
                1
            } else {
                2
            }
        };
        let mut columns = Vec::new();
        for r in 0..m {
            for c in 0..m {
                let (x, z) = ((c as f32 + 0.5) * 0.25 - 6.0, (r as f32 + 0.5) * 0.25 - 6.0);
                columns.push((x, z, region(x)));
            }
        }
        let mut map = CategoricalMap::new(frame, Vocabulary::embedded().categories().len());
        for (i, e) in map.explored.iter_mut().enumerate() {
            *e = if region((i % m) as f32 * 0.25 + 0.125 - 6.0) == 0 { 255 } else { 0 };
        }
        let types = HashMap::from([(0, "bathroom".to_string()), (1, "bedroom".to_string()), (2, "kitchen".to_string())]);
        (House { layout: RoomLayout { types, doors: vec![[0, 1], [1, 2]] }, columns }, map)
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
    fn knowing_the_doors_spreads_what_lies_behind_an_entered_room_into_the_next_one_only() {
        let p = prior();
        let (house, map) = three_rooms_in_a_row();
        // behind a bathroom's door: a bedroom 3 times in 4, a hallway once
        let stats = DoorStats::from_pairs([("bathroom", "bedroom"), ("bathroom", "bedroom"), ("bathroom", "bedroom"), ("bathroom", "hallway")]);
        let run = |goal: &str, k| probabilities(&map, &goal_input(&p, &stats, goal, &house, k).unwrap(), k);
        let (bathroom, bedroom, kitchen) = (0, 24, 47);
        let doors = run("bed", RoomKnowledge::Doors);
        let entered = run("bed", RoomKnowledge::Entered);
        let expected = 0.75 * p.presence("bedroom", "bed").unwrap() + 0.25 * p.presence("hallway", "bed").unwrap();
        assert!((doors[bedroom] - expected).abs() < 1e-6, "{} {expected}", doors[bedroom]);
        assert!(doors[bedroom] > entered[bedroom], "a bed is likelier behind a bathroom's door than anywhere");
        // the entered room and the room two doors away are as Entered has them
        assert_eq!(doors[bathroom], entered[bathroom]);
        assert_eq!(doors[kitchen], entered[kitchen]);
        assert!((doors[kitchen] - p.mean_presence("bed").unwrap()).abs() < 1e-6);
        // a neighbour type the statistics never saw adds nothing
        let none = probabilities(&map, &goal_input(&p, &DoorStats::default(), "bed", &house, RoomKnowledge::Doors).unwrap(), RoomKnowledge::Doors);
        assert_eq!(none, entered);
    }

    #[test]
    fn the_generator_door_statistics_are_distributions_that_pair_bathrooms_with_bedrooms() {
        let stats = DoorStats::from_generator(200, DOOR_STATS_SEED);
        for own in crate::vocab::RoomType::ALL.iter().filter_map(|t| stats.behind(t.as_str())) {
            assert!((own.iter().map(|t| t.1).sum::<f32>() - 1.0).abs() < 1e-4);
        }
        let behind_bathroom = stats.behind("bathroom").expect("bathrooms have doors");
        let share = |t: &str| behind_bathroom.iter().find(|b| b.0 == t).map_or(0.0, |b| b.1);
        assert!(share("bedroom") > 0.4 && share("bedroom") > 4.0 * share("kitchen"), "{behind_bathroom:?}");
        // the plans are the generated houses' plans
        let v = Vocabulary::embedded();
        let house = crate::synth::generate(DOOR_STATS_SEED, 3, v);
        let plan = crate::synth::plan_of(DOOR_STATS_SEED, 3);
        assert_eq!(plan.doors, house.doors);
        assert_eq!(plan.types.iter().map(|t| t.to_string()).collect::<Vec<_>>(), house.rooms.iter().map(|r| r.room_type.clone()).collect::<Vec<_>>());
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
        let layout = read_room_layout(&scene_dir).unwrap().unwrap();
        assert_eq!(layout.types, types);
        assert_eq!(layout.doors, house.doors.iter().map(|d| d.rooms.map(|r| r as i32)).collect::<Vec<_>>());
        assert!(read_room_types(dir.path()).unwrap().is_none(), "no layout in the parent folder");
    }
}
