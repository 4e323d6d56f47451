//! Floor plans with room semantics, in the manner of ProcTHOR's floor-plan step.
//!
//! A house's rooms are a *mix* drawn from HM3DSem: the rounded room counts per type of one of its
//! scenes (`datasets/vocab/hm3dsem_room_mixes.tsv`, derived by `scripts/derive_room_counts.py
//! --mixes`), so a house has as many bedrooms, bathrooms and kitchens as a real one. The rooms are
//! laid out in zones instead of a free split:
//! - the **hub** (the living room, where the front door opens: [`Plan::entrance`]);
//! - the **public column** beside it: further living rooms, rec room, dining room next to the
//!   kitchen, then laundry and garage at the far end;
//! - the **private wing** on the hub's other side: bedrooms (some with an en-suite bathroom),
//!   bathrooms, offices and laundry on one or both sides of a corridor (the hallway) that opens
//!   into the hub — or, in homes without a hallway, around the hub directly.
//!
//! The wing is usually shallower or deeper than the public part and the public column may be
//! shorter than the hub, so footprints are L-, T- and cross-shaped as often as rectangular; the
//! plan is then mirrored and rotated at random. Doors follow adjacency rules: public rooms open
//! into each other and the hub (wide openings), the kitchen opens to the dining room, bathrooms
//! open only to a hallway or their bedroom, the garage to the laundry or kitchen, every wing room
//! to its corridor. A room the rules leave unreachable gets a door to a reachable neighbour.
//! Coordinates are built on a 5 cm grid, so shared walls match exactly.

use std::sync::OnceLock;

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// Smallest side of a room other than a corridor, bathroom or laundry (m).
pub const MIN_ROOM: f32 = 2.4;
/// Wall thickness (m); walls are centred on room boundaries.
pub const WALL_THICKNESS: f32 = 0.1;
/// Door opening height (m).
pub const DOOR_HEIGHT: f32 = 2.1;
/// Largest house extent (m) along either axis.
pub const MAX_EXTENT: f32 = 25.0;

/// The room types of a mix, in the column order of `hm3dsem_room_mixes.tsv`.
pub const MIX_TYPES: [&str; 10] = ["bathroom", "bedroom", "dining_room", "garage", "hallway", "kitchen", "laundry", "living_room", "office", "rec_room"];

/// Rooms of each type ([`MIX_TYPES`] order).
pub type RoomMix = [usize; 10];

/// The embedded HM3DSem room mixes.
pub const ROOM_MIXES_TSV: &str = include_str!("../../datasets/vocab/hm3dsem_room_mixes.tsv");

/// HM3DSem's room mixes with the number of scenes that have each.
pub fn room_mixes() -> &'static [(RoomMix, u32)] {
    static M: OnceLock<Vec<(RoomMix, u32)>> = OnceLock::new();
    M.get_or_init(|| parse_mixes(ROOM_MIXES_TSV).expect("embedded room mixes are valid (tested)"))
}

fn parse_mixes(text: &str) -> std::result::Result<Vec<(RoomMix, u32)>, String> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.starts_with('#') || line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split('\t').collect();
        if f.len() != 11 {
            return Err(format!("line {}: expected 11 fields", i + 1));
        }
        if i > 0 && f[0] == MIX_TYPES[0] {
            if f[..10] != MIX_TYPES {
                return Err(format!("line {}: columns must be {MIX_TYPES:?}", i + 1));
            }
            continue;
        }
        let mut mix = [0usize; 10];
        for (k, m) in mix.iter_mut().enumerate() {
            *m = f[k].parse().map_err(|_| format!("line {}: bad count {:?}", i + 1, f[k]))?;
        }
        let n = f[10].parse().map_err(|_| format!("line {}: bad scene count", i + 1))?;
        out.push((mix, n));
    }
    if out.is_empty() {
        return Err("no mixes".into());
    }
    Ok(out)
}

fn mix_index(ty: &str) -> usize {
    MIX_TYPES.iter().position(|t| *t == ty).expect("a mix type")
}

/// Draws a house's room mix: an HM3DSem scene's, weighted by how many scenes share it, with at
/// least one bedroom and one bathroom (where the ObjectNav bed and toilet belong). With `rooms`,
/// the mix whose total is closest to it (ties at random).
pub fn sample_mix(rng: &mut ChaCha8Rng, rooms: Option<usize>) -> RoomMix {
    let mixes = room_mixes();
    let mut mix = match rooms {
        None => {
            let total: u32 = mixes.iter().map(|m| m.1).sum();
            let mut x = rng.random_range(0..total);
            mixes
                .iter()
                .find(|m| {
                    if x < m.1 {
                        true
                    } else {
                        x -= m.1;
                        false
                    }
                })
                .expect("x < total")
                .0
        }
        Some(n) => {
            let dist = |m: &RoomMix| (m.iter().sum::<usize>() as i64 - n as i64).abs();
            let best = mixes.iter().map(|m| dist(&m.0)).min().expect("mixes are not empty");
            let close: Vec<&RoomMix> = mixes.iter().filter(|m| dist(&m.0) == best).map(|m| &m.0).collect();
            *close[rng.random_range(0..close.len())]
        }
    };
    for ty in ["bedroom", "bathroom"] {
        let k = mix_index(ty);
        mix[k] = mix[k].max(1);
    }
    mix
}

/// An axis-aligned rectangle in the floor plane: `x` and `z` world coordinates.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Rect {
    pub x0: f32,
    pub z0: f32,
    pub x1: f32,
    pub z1: f32,
}

impl Rect {
    pub fn area(&self) -> f32 {
        (self.x1 - self.x0) * (self.z1 - self.z0)
    }
    pub fn width(&self) -> f32 {
        self.x1 - self.x0
    }
    pub fn depth(&self) -> f32 {
        self.z1 - self.z0
    }
    pub fn shrink(&self, m: f32) -> Rect {
        Rect { x0: self.x0 + m, z0: self.z0 + m, x1: self.x1 - m, z1: self.z1 - m }
    }
    pub fn overlaps(&self, o: &Rect) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.z0 < o.z1 && o.z0 < self.z1
    }
    pub fn contains(&self, x: f32, z: f32) -> bool {
        x >= self.x0 && x <= self.x1 && z >= self.z0 && z <= self.z1
    }
    /// Distance from a point to the rectangle (0 inside).
    pub fn distance(&self, x: f32, z: f32) -> f32 {
        let dx = (self.x0 - x).max(0.0).max(x - self.x1);
        let dz = (self.z0 - z).max(0.0).max(z - self.z1);
        (dx * dx + dz * dz).sqrt()
    }
}

/// A straight wall on a room boundary. `along_x`: the wall runs along x at `z = at`;
/// otherwise along z at `x = at`. It spans `from..to` along its direction.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Wall {
    pub along_x: bool,
    pub at: f32,
    pub from: f32,
    pub to: f32,
    /// Door openings on this wall as `(lo, hi)` along its direction, sorted.
    pub openings: Vec<(f32, f32)>,
    /// Room the wall is attributed to (its region).
    pub room: usize,
}

/// A door (or a wide open passage) between two rooms.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Door {
    pub rooms: [usize; 2],
    /// Centre of the opening in the floor plane (x, z).
    pub center: [f32; 2],
    pub width: f32,
    /// Index into [`Plan::walls`].
    pub wall: usize,
}

/// A floor plan.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Bounding rectangle of the rooms (the house itself may be L- or T-shaped inside it).
    pub footprint: Rect,
    pub rooms: Vec<Rect>,
    /// Room type of each room ([`MIX_TYPES`]).
    pub types: Vec<&'static str>,
    /// The hub room, where the front door would open (no exterior opening is cut: the agent
    /// never leaves the house).
    pub entrance: usize,
    pub walls: Vec<Wall>,
    pub doors: Vec<Door>,
}

/// Grid unit of the layout (m).
const U: f32 = 0.05;

fn q(m: f32) -> i32 {
    (m / U).round() as i32
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct IRect {
    x0: i32,
    z0: i32,
    x1: i32,
    z1: i32,
}

/// How two rooms the rules link are joined.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Link {
    Door,
    Open,
    /// A door to an en-suite bathroom, cut at the end of the wall nearest the bedroom's own door
    /// (so the far wall stays free for the bed).
    EnSuite,
}

#[derive(Default)]
struct Layout {
    rooms: Vec<IRect>,
    types: Vec<&'static str>,
    links: Vec<(usize, usize, Link)>,
    hub: usize,
}

impl Layout {
    fn add(&mut self, ty: &'static str, r: IRect) -> usize {
        self.rooms.push(r);
        self.types.push(ty);
        self.rooms.len() - 1
    }
    fn extent(&self) -> (i32, i32) {
        let x = self.rooms.iter().map(|r| r.x1).max().unwrap_or(0) - self.rooms.iter().map(|r| r.x0).min().unwrap_or(0);
        let z = self.rooms.iter().map(|r| r.z1).max().unwrap_or(0) - self.rooms.iter().map(|r| r.z0).min().unwrap_or(0);
        (x, z)
    }
}

/// Typical floor area of a room type (m²): mean and spread.
fn typical_area(ty: &str) -> (f32, f32) {
    match ty {
        "bedroom" => (12.5, 3.0),
        "bathroom" => (5.0, 1.2),
        "kitchen" => (11.0, 3.0),
        "living_room" => (22.0, 5.0),
        "dining_room" => (12.0, 3.0),
        "office" => (9.0, 2.0),
        "laundry" => (5.0, 1.2),
        "rec_room" => (20.0, 5.0),
        "garage" => (24.0, 5.0),
        _ => (8.0, 2.0), // hallway used as a hub or foyer
    }
}

fn area(rng: &mut ChaCha8Rng, ty: &str, scale: f32) -> f32 {
    let (m, s) = typical_area(ty);
    (m + rng.random_range(-s..s)) * scale
}

/// Smallest side along a row for a room type (m).
fn min_len(ty: &str) -> f32 {
    match ty {
        "bathroom" | "laundry" => 1.8,
        "bedroom" => 2.9,     // a bed and a lane beside it
        "dining_room" => 3.2, // a table with chairs on both sides
        _ => MIN_ROOM,
    }
}

/// Makes a plan for a room mix (see the module doc). Rooms that do not fit within
/// [`MAX_EXTENT`] even at smaller sizes are left out, the most numerous private type first.
pub fn make_plan(rng: &mut ChaCha8Rng, mix: &RoomMix) -> Plan {
    let mut mix = *mix;
    let mut scale = 1.0f32;
    let limit = q(MAX_EXTENT);
    let layout = loop {
        let l = layout(rng, &mix, scale);
        let (x, z) = l.extent();
        if x <= limit && z <= limit {
            break l;
        }
        if scale > 0.65 {
            scale *= 0.85;
            continue;
        }
        // drop a room: the most numerous of bedroom, bathroom, office, hallway (keeping one of each)
        let k = ["bedroom", "bathroom", "office", "hallway", "rec_room", "living_room", "kitchen"]
            .iter()
            .map(|t| mix_index(t))
            .filter(|&k| mix[k] > 1 || (mix[k] == 1 && !matches!(MIX_TYPES[k], "bedroom" | "bathroom")))
            .max_by_key(|&k| (mix[k], std::cmp::Reverse(k)));
        match k {
            Some(k) => mix[k] -= 1,
            None => break l, // a minimal mix always fits; kept for safety
        }
    };
    finish(rng, layout)
}

/// One row entry of the private wing: a room and its en-suite bathrooms, along the row.
struct Unit {
    rooms: Vec<(&'static str, f32)>,
}

impl Unit {
    /// Index of the unit's own room (its en-suites flank it).
    fn main(&self) -> usize {
        if self.rooms.len() == 3 { 1 } else { 0 }
    }
    fn len(&self) -> f32 {
        self.rooms.iter().map(|r| r.1).sum()
    }
}

fn layout(rng: &mut ChaCha8Rng, mix: &RoomMix, scale: f32) -> Layout {
    let mut left = *mix;
    let mut take = |ty: &str| {
        let k = mix_index(ty);
        if left[k] > 0 {
            left[k] -= 1;
            true
        } else {
            false
        }
    };
    let hub_ty: &'static str = ["living_room", "rec_room", "hallway", "kitchen"].into_iter().find(|t| take(t)).unwrap_or("living_room");
    let count = |left: &RoomMix, ty: &str| left[mix_index(ty)];
    // Public column, hub side first: extra hallways as an entry hall, living rooms, rec rooms,
    // dining rooms (the last one beside the first kitchen), kitchens, laundry and garage.
    let mut column: Vec<&'static str> = Vec::new();
    let hallways = count(&left, "hallway");
    for _ in 2..hallways {
        column.push("hallway");
    }
    for ty in ["living_room", "rec_room", "dining_room", "kitchen"] {
        column.extend(std::iter::repeat_n(ty, count(&left, ty)));
    }
    // a home office sits off the living area as often as in the bedroom wing
    let mut offices = count(&left, "office");
    while offices > 0 && rng.random_bool(0.5) {
        column.push("office");
        offices -= 1;
    }
    let garages = count(&left, "garage");
    let mut laundries = count(&left, "laundry");
    if garages > 0 && laundries > 0 {
        column.push("laundry");
        laundries -= 1;
    }
    column.extend(std::iter::repeat_n("garage", garages));
    // Private wing units.
    let mut corridor = hallways.min(2);
    let d_row = rng.random_range(3.0..4.0f32) * scale.sqrt();
    let row_len = |rng: &mut ChaCha8Rng, ty: &'static str| (ty, (area(rng, ty, scale) / d_row).max(min_len(ty)));
    let mut units: Vec<Unit> = Vec::new();
    let bedrooms = count(&left, "bedroom");
    for _ in 0..bedrooms {
        let u = vec![row_len(rng, "bedroom")];
        units.push(Unit { rooms: u });
    }
    let mut bathrooms = count(&left, "bathroom");
    let mut singles: Vec<&'static str> = Vec::new();
    singles.extend(std::iter::repeat_n("office", offices));
    singles.extend(std::iter::repeat_n("laundry", laundries));
    // Bathrooms: en-suite with a bedroom, or off the corridor (the first one always, where there is one).
    if corridor > 0 && bathrooms > 0 {
        singles.push("bathroom");
        bathrooms -= 1;
    }
    // At most two en-suites per bedroom, one on each side of it; more bathrooms need a hallway.
    let mut b = 0;
    while bathrooms > 0 {
        let k = b % bedrooms.max(1);
        let room_left = k < units.len() && units[k].rooms.len() < 3;
        if room_left && (corridor == 0 || rng.random_bool(0.6)) {
            let bath = row_len(rng, "bathroom");
            let at = if units[k].rooms.len() == 2 { 0 } else { 1 };
            units[k].rooms.insert(at, bath);
        } else {
            corridor = corridor.max(1);
            singles.push("bathroom");
        }
        b += 1;
        bathrooms -= 1;
    }
    for ty in singles {
        units.push(Unit { rooms: vec![row_len(rng, ty)] });
    }
    for i in (1..units.len()).rev() {
        let j = rng.random_range(0..=i);
        units.swap(i, j);
    }
    // Public sizes.
    let wa = rng.random_range(3.2..4.4f32) * scale.sqrt();
    let col_len: Vec<f32> = column.iter().map(|ty| (area(rng, ty, scale) / wa).max(min_len(ty))).collect();
    let d_a: f32 = col_len.iter().sum();
    let hub_area = area(rng, hub_ty, scale);
    // Hub-only homes (no hallway): wing rooms along the hub's side and top; too many → a corridor.
    let wc = rng.random_range(1.2..1.6f32);
    let hub_mode_fits = |d: f32, wb: f32| {
        let mut side = 0.0;
        let mut ends = [0.0f32; 2];
        'units: for u in &units {
            if side + u.len() <= d + 0.01 {
                side += u.len();
                continue;
            }
            for e in &mut ends {
                if *e + u.len().min(wb) <= wb + 0.01 {
                    *e += u.len().min(wb);
                    continue 'units;
                }
            }
            return false;
        }
        true
    };
    let hub_is_hall = hub_ty == "hallway";
    let hub_w = |d: f32| if hub_is_hall { (hub_area / d).clamp(1.6, 2.2) } else { (hub_area / d).clamp(3.2, 7.0) };
    if corridor == 0 && !units.is_empty() {
        let d = d_a.max(4.0).max(hub_area.sqrt());
        if !hub_mode_fits(d.max(units.iter().map(Unit::len).fold(0.0, f32::max)), hub_w(d)) {
            corridor = 1; // a home this size has a hallway
        }
    }
    // Wing rows (corridor mode): greedy balance into one or two rows.
    let mut rows: [Vec<usize>; 2] = [Vec::new(), Vec::new()];
    let mut lens = [0f32; 2];
    if corridor > 0 {
        let two = units.len() >= 3;
        for (i, u) in units.iter().enumerate() {
            let r = if two && lens[1] < lens[0] { 1 } else { 0 };
            rows[r].push(i);
            lens[r] += u.len();
        }
    }
    let wing_depth = if corridor > 0 { d_row + wc + if rows[1].is_empty() { 0.0 } else { d_row } } else { d_row };
    let mut d = d_a.max(4.0).max(if corridor > 0 { wing_depth } else { 0.0 });
    if corridor == 0 {
        d = d.max(hub_area.sqrt()).max(units.iter().map(Unit::len).fold(0.0, f32::max));
    }
    let wb = hub_w(d);
    let mut l = Layout::default();
    let (di, wai, wbi) = (q(d), q(wa), q(wb));
    let xa = if column.is_empty() { 0 } else { wai };
    let xb = xa + wbi;
    l.hub = l.add(hub_ty, IRect { x0: xa, z0: 0, x1: xb, z1: di });
    // Public column: stretched to the hub's depth unless that would bloat it, then aligned top or bottom.
    if !column.is_empty() {
        let stretch = if d / d_a.max(1e-3) <= 1.3 { d / d_a } else { 1.0 };
        let span = if stretch > 1.0 { di } else { q(d_a).min(di) };
        let z_start = if span < di && rng.random_bool(0.5) { di - span } else { 0 };
        let mut z = z_start;
        let mut prev: Option<usize> = None;
        let total: f32 = col_len.iter().sum();
        let mut acc = 0.0f32;
        for (k, ty) in column.iter().enumerate() {
            acc += col_len[k];
            let z1 = if k + 1 == column.len() { z_start + span } else { z_start + (span as f32 * acc / total).round() as i32 };
            let r = l.add(ty, IRect { x0: 0, z0: z, x1: wai, z1 });
            // public rooms open into the hub; service rooms only into their neighbours
            match *ty {
                "garage" | "laundry" => {}
                "kitchen" => l.links.push((l.hub, r, Link::Door)),
                _ => l.links.push((l.hub, r, Link::Open)),
            }
            if let Some(p) = prev {
                let pair = (l.types[p], *ty);
                let link = match pair {
                    ("dining_room", "kitchen") => Some(Link::Open),
                    ("kitchen", "laundry") | ("laundry", "garage") | ("kitchen", "garage") | ("garage", "garage") => Some(Link::Door),
                    _ => None,
                };
                if let Some(link) = link {
                    l.links.push((p, r, link));
                }
            }
            prev = Some(r);
            z = z1;
        }
    }
    let dri = q(d_row);
    if corridor > 0 {
        let wci = q(wc);
        let wing = q(wing_depth);
        let z0 = match rng.random_range(0..3) {
            0 => 0,
            1 => di - wing,
            _ => (di - wing) / 2,
        }
        .max(0);
        let (row_a, cz0, row_b) = (z0, z0 + dri, z0 + dri + wci);
        let row_i = |row: &Vec<usize>| row.iter().flat_map(|&u| units[u].rooms.iter().map(|r| q(r.1))).sum::<i32>();
        let lc = row_i(&rows[0]).max(row_i(&rows[1])).max(q(wc + 1.0));
        // Row rooms' x ranges first: the corridor is cut only where no room would be left with
        // less than a door's width of wall on either piece.
        let mut spans: Vec<Vec<(i32, i32)>> = Vec::new();
        for row in &rows {
            let mut x = xb;
            for &u in row {
                let mut v = Vec::new();
                for &(_, len) in &units[u].rooms {
                    v.push((x, x + q(len)));
                    x += q(len);
                }
                spans.push(v);
            }
        }
        let door_w = q(1.35);
        let cut = (corridor == 2 && lc >= q(5.0))
            .then(|| {
                spans
                    .iter()
                    .flatten()
                    .map(|s| s.1)
                    .filter(|&c| c > xb + lc * 3 / 10 && c < xb + lc * 7 / 10)
                    .filter(|&c| spans.iter().flatten().all(|&(a, b)| !(a < c && c < b) || (c - a).max(b - c) >= door_w))
                    .min_by_key(|&c| (c - (xb + lc / 2)).abs())
            })
            .flatten();
        let mut halls = Vec::new();
        match cut {
            Some(cut) => {
                halls.push(l.add("hallway", IRect { x0: xb, z0: cz0, x1: cut, z1: cz0 + wci }));
                halls.push(l.add("hallway", IRect { x0: cut, z0: cz0, x1: xb + lc, z1: cz0 + wci }));
                l.links.push((halls[0], halls[1], Link::Open));
            }
            None => halls.push(l.add("hallway", IRect { x0: xb, z0: cz0, x1: xb + lc, z1: cz0 + wci })),
        }
        l.links.push((l.hub, halls[0], Link::Open));
        let mut span = spans.iter();
        for (r, row) in rows.iter().enumerate() {
            let (z_lo, z_hi) = if r == 0 { (row_a, row_a + dri) } else { (row_b, row_b + dri) };
            for &u in row {
                let xs = span.next().expect("one span list per unit");
                let mut ids = Vec::new();
                for (k, (&(ty, _), &(x0, x1))) in units[u].rooms.iter().zip(xs).enumerate() {
                    ids.push(l.add(ty, IRect { x0, z0: z_lo, x1, z1: z_hi }));
                    if k == units[u].main() {
                        // door to the corridor piece it shares the most wall with
                        let hall = *halls.iter().max_by_key(|&&h| overlap(l.rooms[h].x0, l.rooms[h].x1, x0, x1)).expect("a corridor");
                        l.links.push((hall, *ids.last().expect("just added"), Link::Door));
                    }
                }
                link_unit(&mut l, &ids, units[u].main());
            }
        }
    } else {
        // around the hub: along its free side, then above and below it
        let z_off = if rng.random_bool(0.5) { 0 } else { di - q(units.iter().map(Unit::len).sum::<f32>()).min(di) };
        let mut side = 0i32;
        let mut rest = Vec::new();
        for u in &units {
            if side + q(u.len()) > di {
                rest.push(u);
                continue;
            }
            let mut ids = Vec::new();
            for &(ty, rl) in &u.rooms {
                let z = z_off + side;
                ids.push(l.add(ty, IRect { x0: xb, z0: z, x1: xb + dri, z1: z + q(rl) }));
                side += q(rl);
            }
            l.links.push((l.hub, ids[u.main()], Link::Door));
            link_unit(&mut l, &ids, u.main());
        }
        // rounded lengths may run past the hub: it grows to the wing's end
        let hub = l.hub;
        l.rooms[hub].z1 = l.rooms[hub].z1.max(z_off + side);
        let (hz0, hz1) = (l.rooms[hub].z0, l.rooms[hub].z1);
        let mut ends = [0i32; 2];
        for u in rest {
            let len = q(u.len());
            // squeezed to the hub's width, each room keeping its minimum
            let e = if ends[0] + len.min(wbi) <= wbi || ends[0] <= ends[1] { 0 } else { 1 };
            let mut ids = Vec::new();
            for &(ty, rl) in &u.rooms {
                let li = ((q(rl) as f32 * (wbi as f32 / len.max(wbi) as f32)) as i32).max(q(min_len(ty)));
                let x0 = xa + ends[e];
                let (z0, z1) = if e == 0 { (hz0 - dri, hz0) } else { (hz1, hz1 + dri) };
                ids.push(l.add(ty, IRect { x0, z0, x1: x0 + li, z1 }));
                ends[e] += li;
            }
            l.links.push((l.hub, ids[u.main()], Link::Door));
            link_unit(&mut l, &ids, u.main());
        }
    }
    l
}

/// En-suite doors: every room of a unit opens to its main room.
fn link_unit(l: &mut Layout, ids: &[usize], main: usize) {
    for (k, &id) in ids.iter().enumerate() {
        if k != main {
            l.links.push((ids[main], id, Link::EnSuite));
        }
    }
}

fn overlap(a0: i32, a1: i32, b0: i32, b1: i32) -> i32 {
    (a1.min(b1) - a0.max(b0)).max(0)
}

/// A boundary segment shared by two rooms: `along_x` at `at`, from `lo` to `hi` (grid units).
struct Shared {
    a: usize,
    b: usize,
    along_x: bool,
    at: i32,
    lo: i32,
    hi: i32,
}

fn shared_edges(rooms: &[IRect]) -> Vec<Shared> {
    let mut out = Vec::new();
    for a in 0..rooms.len() {
        for b in a + 1..rooms.len() {
            let (p, r) = (rooms[a], rooms[b]);
            for (at_p, at_r, along_x) in [(p.x1, r.x0, false), (p.x0, r.x1, false), (p.z1, r.z0, true), (p.z0, r.z1, true)] {
                if at_p != at_r {
                    continue;
                }
                let (lo, hi) = if along_x { (p.x0.max(r.x0), p.x1.min(r.x1)) } else { (p.z0.max(r.z0), p.z1.min(r.z1)) };
                if hi > lo {
                    out.push(Shared { a, b, along_x, at: at_p, lo, hi });
                }
            }
        }
    }
    out
}

/// Mirrors and rotates the layout at random, builds walls and cuts the doors.
fn finish(rng: &mut ChaCha8Rng, mut l: Layout) -> Plan {
    let (mx, mz, swap) = (rng.random_bool(0.5), rng.random_bool(0.5), rng.random_bool(0.5));
    for r in &mut l.rooms {
        if mx {
            (r.x0, r.x1) = (-r.x1, -r.x0);
        }
        if mz {
            (r.z0, r.z1) = (-r.z1, -r.z0);
        }
        if swap {
            *r = IRect { x0: r.z0, z0: r.x0, x1: r.z1, z1: r.x1 };
        }
    }
    let (ox, oz) = (l.rooms.iter().map(|r| r.x0).min().unwrap_or(0), l.rooms.iter().map(|r| r.z0).min().unwrap_or(0));
    for r in &mut l.rooms {
        *r = IRect { x0: r.x0 - ox, z0: r.z0 - oz, x1: r.x1 - ox, z1: r.z1 - oz };
    }
    let shared = shared_edges(&l.rooms);
    let f = |v: i32| v as f32 * U;
    let mut walls: Vec<Wall> = shared.iter().map(|s| Wall { along_x: s.along_x, at: f(s.at), from: f(s.lo), to: f(s.hi), openings: vec![], room: s.a }).collect();
    // Exterior walls: every room edge less the parts it shares.
    for (i, r) in l.rooms.iter().enumerate() {
        for (along_x, at, lo, hi) in [(true, r.z0, r.x0, r.x1), (true, r.z1, r.x0, r.x1), (false, r.x0, r.z0, r.z1), (false, r.x1, r.z0, r.z1)] {
            let mut cover: Vec<(i32, i32)> = shared.iter().filter(|s| (s.a == i || s.b == i) && s.along_x == along_x && s.at == at).map(|s| (s.lo, s.hi)).collect();
            cover.sort();
            let mut cursor = lo;
            for (a, b) in cover.into_iter().chain(std::iter::once((hi, hi))) {
                if a > cursor {
                    walls.push(Wall { along_x, at: f(at), from: f(cursor), to: f(a), openings: vec![], room: i });
                }
                cursor = cursor.max(b);
            }
        }
    }
    // Doors: the rules' links, then whatever keeps every room reachable.
    let seg = |a: usize, b: usize| shared.iter().position(|s| (s.a, s.b) == (a.min(b), a.max(b)));
    let fits = |k: usize, link: Link| f(shared[k].hi - shared[k].lo) >= if link == Link::Open { 1.0 } else { 1.35 };
    let mut links: Vec<(usize, usize, Link)> = l.links.iter().copied().filter(|&(a, b, link)| seg(a, b).is_some_and(|k| fits(k, link))).collect();
    let n = l.rooms.len();
    loop {
        let reach = reachable(n, l.hub, &links);
        if reach.iter().all(|&r| r) {
            break;
        }
        let extra =
            shared.iter().filter(|s| reach[s.a] != reach[s.b] && f(s.hi - s.lo) >= 1.35).max_by_key(|s| (l.types[s.a] == "hallway" || l.types[s.b] == "hallway", s.hi - s.lo));
        match extra {
            Some(s) => links.push((s.a, s.b, Link::Door)),
            None => break, // cannot happen: the layout's rooms touch along ≥ 1.8 m (tested)
        }
    }
    let mut doors = Vec::new();
    for &(a, b, link) in &links {
        let k = seg(a, b).expect("links were filtered to shared walls");
        let s = &shared[k];
        let len = f(s.hi - s.lo);
        let (w, margin) = match link {
            Link::Door | Link::EnSuite => (rng.random_range(0.85..1.05f32).min(len - 0.5), 0.25),
            Link::Open => (rng.random_range(1.4..2.4f32).min(len - 0.2), 0.1),
        };
        let (lo, hi) = (f(s.lo) + margin + w / 2.0, f(s.hi) - margin - w / 2.0);
        let mut c = if hi > lo { rng.random_range(lo..=hi) } else { 0.5 * (lo + hi) };
        if link == Link::EnSuite {
            if let Some(entry) = doors.iter().find(|d: &&Door| d.rooms.contains(&a)) {
                let e = if s.along_x { entry.center[0] } else { entry.center[1] };
                c = if (e - lo).abs() <= (e - hi).abs() { lo } else { hi };
            }
        }
        walls[k].openings.push((c - w / 2.0, c + w / 2.0));
        let center = if s.along_x { [c, f(s.at)] } else { [f(s.at), c] };
        doors.push(Door { rooms: [a, b], center, width: w, wall: k });
    }
    let (mut walls, remap) = merge_collinear(walls);
    for d in &mut doors {
        d.wall = remap[d.wall];
    }
    for w in &mut walls {
        w.openings.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    let rooms: Vec<Rect> = l.rooms.iter().map(|r| Rect { x0: f(r.x0), z0: f(r.z0), x1: f(r.x1), z1: f(r.z1) }).collect();
    let footprint = Rect { x0: 0.0, z0: 0.0, x1: rooms.iter().map(|r| r.x1).fold(0.0, f32::max), z1: rooms.iter().map(|r| r.z1).fold(0.0, f32::max) };
    Plan { footprint, rooms, types: l.types, entrance: l.hub, walls, doors }
}

/// Joins walls that continue each other on one line into one wall (the first one's room), so a
/// wall's end meets only perpendicular walls; returns the walls and where each old one went.
fn merge_collinear(walls: Vec<Wall>) -> (Vec<Wall>, Vec<usize>) {
    let mut order: Vec<usize> = (0..walls.len()).collect();
    order.sort_by(|&a, &b| {
        let (p, q) = (&walls[a], &walls[b]);
        p.along_x.cmp(&q.along_x).then(p.at.total_cmp(&q.at)).then(p.from.total_cmp(&q.from))
    });
    let mut out: Vec<Wall> = Vec::new();
    let mut remap = vec![0; walls.len()];
    for i in order {
        let w = &walls[i];
        match out.last_mut() {
            Some(last) if last.along_x == w.along_x && (last.at - w.at).abs() < 1e-4 && (last.to - w.from).abs() < 1e-4 => {
                last.to = w.to;
                last.openings.extend(w.openings.iter().copied());
            }
            _ => out.push(w.clone()),
        }
        remap[i] = out.len() - 1;
    }
    (out, remap)
}

fn reachable(n: usize, from: usize, links: &[(usize, usize, Link)]) -> Vec<bool> {
    let mut seen = vec![false; n];
    let mut stack = vec![from];
    seen[from] = true;
    while let Some(r) = stack.pop() {
        for &(a, b, _) in links {
            for (p, q) in [(a, b), (b, a)] {
                if p == r && !seen[q] {
                    seen[q] = true;
                    stack.push(q);
                }
            }
        }
    }
    seen
}

/// True if every room is reachable from room 0 through doors.
pub fn rooms_connected(plan: &Plan) -> bool {
    let links: Vec<(usize, usize, Link)> = plan.doors.iter().map(|d| (d.rooms[0], d.rooms[1], Link::Door)).collect();
    reachable(plan.rooms.len(), 0, &links).into_iter().all(|s| s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn plans(n: u64) -> impl Iterator<Item = (u64, Plan)> {
        (0..n).map(|seed| {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let mix = sample_mix(&mut rng, None);
            (seed, make_plan(&mut rng, &mix))
        })
    }

    #[test]
    fn the_embedded_mixes_parse_and_malformed_ones_are_refused() {
        let m = room_mixes();
        assert!(m.len() > 100);
        assert_eq!(m.iter().map(|x| x.1).sum::<u32>(), 181, "one mix per HM3DSem scene with region votes");
        assert!(parse_mixes("1\t2\n").is_err());
        assert!(parse_mixes("bathroom\tbedroom\tdining_room\tgarage\thallway\tkitchen\tlaundry\toffice\tliving_room\trec_room\tscenes\n").is_err());
    }

    #[test]
    fn every_plan_is_connected_without_overlaps_and_within_the_size_limit() {
        for (seed, plan) in plans(300) {
            assert!(rooms_connected(&plan), "seed {seed}");
            assert!(plan.footprint.width() <= MAX_EXTENT + 1e-3 && plan.footprint.depth() <= MAX_EXTENT + 1e-3, "seed {seed}");
            for (i, a) in plan.rooms.iter().enumerate() {
                assert!(a.width().min(a.depth()) >= 1.2 - 1e-3, "seed {seed}: room {i} {a:?}");
                for b in &plan.rooms[i + 1..] {
                    assert!(!a.overlaps(b), "seed {seed}: {a:?} overlaps {b:?}");
                }
            }
            for d in &plan.doors {
                assert!(d.width >= 0.8, "seed {seed}: door {d:?}");
            }
        }
    }

    #[test]
    fn doors_follow_the_adjacency_rules() {
        let (mut kitchens_with_dining, mut kitchen_dining_open, mut non_rect) = (0usize, 0usize, 0usize);
        for (seed, plan) in plans(300) {
            let ty = |r: usize| plan.types[r];
            for (r, t) in plan.types.iter().enumerate() {
                let others: Vec<&str> = plan.doors.iter().filter(|d| d.rooms.contains(&r)).map(|d| ty(d.rooms[0] + d.rooms[1] - r)).collect();
                if *t == "bathroom" {
                    assert!(!others.is_empty() && others.iter().all(|o| matches!(*o, "hallway" | "bedroom")), "seed {seed}: bathroom {r} opens to {others:?}");
                }
                if *t == "garage" {
                    assert!(
                        others.iter().all(|o| matches!(*o, "laundry" | "kitchen" | "garage" | "hallway" | "living_room" | "rec_room" | "dining_room")),
                        "seed {seed}: {others:?}"
                    );
                }
            }
            if plan.types.contains(&"kitchen") && plan.types.contains(&"dining_room") {
                kitchens_with_dining += 1;
                kitchen_dining_open += plan.doors.iter().any(|d| {
                    let mut t = [ty(d.rooms[0]), ty(d.rooms[1])];
                    t.sort();
                    t == ["dining_room", "kitchen"]
                }) as usize;
            }
            let area: f32 = plan.rooms.iter().map(Rect::area).sum();
            non_rect += (area < plan.footprint.area() - 0.5) as usize;
            assert!(matches!(plan.types[plan.entrance], "living_room" | "rec_room" | "hallway" | "kitchen"));
        }
        assert!(kitchens_with_dining > 10 && kitchen_dining_open == kitchens_with_dining, "{kitchen_dining_open} of {kitchens_with_dining} houses");
        assert!(non_rect >= 60, "only {non_rect} of 300 footprints are L-, T- or otherwise non-rectangular");
    }

    #[test]
    fn mixes_follow_hm3dsem_with_a_bedroom_and_a_bathroom() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut bed = 0usize;
        for _ in 0..2000 {
            let m = sample_mix(&mut rng, None);
            assert!(m[mix_index("bedroom")] >= 1 && m[mix_index("bathroom")] >= 1);
            bed += m[mix_index("bedroom")];
        }
        let mean = bed as f32 / 2000.0;
        assert!((2.7..3.4).contains(&mean), "bedrooms per house {mean} (HM3DSem 3.03)");
        let m = sample_mix(&mut rng, Some(14));
        assert_eq!(m.iter().sum::<usize>(), 14);
    }
}
