//! Floor plans: a rectangular footprint split recursively (BSP) into rooms, walls on the outline
//! and on every split line, and doors that connect the two sides of every split (so every room
//! is reachable), plus a few extra doors.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

/// Smallest room side (m).
pub const MIN_ROOM: f32 = 2.3;
/// Wall thickness (m); walls are centred on room boundaries.
pub const WALL_THICKNESS: f32 = 0.1;
/// Door opening height (m).
pub const DOOR_HEIGHT: f32 = 2.1;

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

/// A door between two rooms.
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
    pub footprint: Rect,
    pub rooms: Vec<Rect>,
    pub walls: Vec<Wall>,
    pub doors: Vec<Door>,
}

struct Node {
    rect: Rect,
    children: Option<(usize, usize)>,
    /// (split perpendicular to x?, position)
    split: Option<(bool, f32)>,
}

/// Makes a plan with about `rooms` rooms (fewer if the footprint cannot hold them).
pub fn make_plan(rng: &mut ChaCha8Rng, width: f32, depth: f32, rooms: usize) -> Plan {
    let footprint = Rect { x0: 0.0, z0: 0.0, x1: width, z1: depth };
    let mut nodes = vec![Node { rect: footprint, children: None, split: None }];
    let mut leaves = vec![0usize];
    while leaves.len() < rooms {
        // split the largest leaf that can be split
        let mut order: Vec<usize> = (0..leaves.len()).collect();
        order.sort_by(|&a, &b| nodes[leaves[b]].rect.area().total_cmp(&nodes[leaves[a]].rect.area()).then(a.cmp(&b)));
        let Some(pos) = order.into_iter().find(|&i| {
            let r = nodes[leaves[i]].rect;
            r.width().max(r.depth()) >= 2.0 * MIN_ROOM
        }) else {
            break;
        };
        let id = leaves.remove(pos);
        let r = nodes[id].rect;
        let cut_x = r.width() >= r.depth(); // cut perpendicular to x (a wall along z)
        let len = if cut_x { r.width() } else { r.depth() };
        let lo = MIN_ROOM.max(0.35 * len);
        let hi = (len - MIN_ROOM).min(0.65 * len);
        let at = if hi > lo { rng.random_range(lo..hi) } else { 0.5 * len };
        let (a, b) = if cut_x {
            (Rect { x1: r.x0 + at, ..r }, Rect { x0: r.x0 + at, ..r })
        } else {
            (Rect { z1: r.z0 + at, ..r }, Rect { z0: r.z0 + at, ..r })
        };
        let (ia, ib) = (nodes.len(), nodes.len() + 1);
        nodes.push(Node { rect: a, children: None, split: None });
        nodes.push(Node { rect: b, children: None, split: None });
        nodes[id].children = Some((ia, ib));
        nodes[id].split = Some((cut_x, if cut_x { r.x0 + at } else { r.z0 + at }));
        leaves.insert(pos, ia);
        leaves.insert(pos + 1, ib);
    }
    let room_of_node: std::collections::HashMap<usize, usize> = leaves.iter().enumerate().map(|(i, &n)| (n, i)).collect();
    let rooms: Vec<Rect> = leaves.iter().map(|&n| nodes[n].rect).collect();
    let mut walls = Vec::new();
    // Outline.
    let first_touching = |along_x: bool, at: f32| {
        rooms
            .iter()
            .position(|r| if along_x { (r.z0 - at).abs() < 1e-4 || (r.z1 - at).abs() < 1e-4 } else { (r.x0 - at).abs() < 1e-4 || (r.x1 - at).abs() < 1e-4 })
            .unwrap_or(0)
    };
    for (along_x, at, from, to) in [(true, 0.0, 0.0, width), (true, depth, 0.0, width), (false, 0.0, 0.0, depth), (false, width, 0.0, depth)] {
        walls.push(Wall { along_x, at, from, to, openings: vec![], room: first_touching(along_x, at) });
    }
    let mut doors = Vec::new();
    for n in 0..nodes.len() {
        let (Some((ca, cb)), Some((cut_x, at))) = (nodes[n].children, nodes[n].split) else { continue };
        let r = nodes[n].rect;
        let along_x = !cut_x;
        let (from, to) = if along_x { (r.x0, r.x1) } else { (r.z0, r.z1) };
        let side = |root: usize, low_side: bool| -> Vec<usize> {
            leaves_under(&nodes, root)
                .into_iter()
                .filter(|&l| {
                    let q = nodes[l].rect;
                    let edge = match (along_x, low_side) {
                        (true, true) => q.z1,
                        (true, false) => q.z0,
                        (false, true) => q.x1,
                        (false, false) => q.x0,
                    };
                    (edge - at).abs() < 1e-4
                })
                .collect()
        };
        let a_side = side(ca, true);
        let b_side = side(cb, false);
        let mut pairs = Vec::new();
        for &la in &a_side {
            for &lb in &b_side {
                let (qa, qb) = (nodes[la].rect, nodes[lb].rect);
                let (lo, hi) = if along_x { (qa.x0.max(qb.x0), qa.x1.min(qb.x1)) } else { (qa.z0.max(qb.z0), qa.z1.min(qb.z1)) };
                if hi - lo >= 1.5 {
                    pairs.push((room_of_node[&la], room_of_node[&lb], lo, hi));
                }
            }
        }
        let wall_index = walls.len();
        walls.push(Wall { along_x, at, from, to, openings: vec![], room: room_of_node[&a_side.first().copied().unwrap_or_else(|| leaves_under(&nodes, ca)[0])] });
        if pairs.is_empty() {
            continue; // cannot happen with MIN_ROOM ≥ 1.5 m, kept for safety
        }
        let main = rng.random_range(0..pairs.len());
        for (i, &(ra, rb, lo, hi)) in pairs.iter().enumerate() {
            if i != main && !rng.random_bool(0.2) {
                continue;
            }
            let w = rng.random_range(0.85..1.05f32).min(hi - lo - 0.3);
            let margin = ((hi - lo - w) / 2.0).min(0.35) * 0.9;
            let c = rng.random_range(lo + margin + w / 2.0..=hi - margin - w / 2.0);
            walls[wall_index].openings.push((c - w / 2.0, c + w / 2.0));
            let center = if along_x { [c, at] } else { [at, c] };
            doors.push(Door { rooms: [ra, rb], center, width: w, wall: wall_index });
        }
        walls[wall_index].openings.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    Plan { footprint, rooms, walls, doors }
}

fn leaves_under(nodes: &[Node], root: usize) -> Vec<usize> {
    let mut out = Vec::new();
    let mut stack = vec![root];
    while let Some(n) = stack.pop() {
        match nodes[n].children {
            Some((a, b)) => {
                stack.push(b);
                stack.push(a);
            }
            None => out.push(n),
        }
    }
    out
}

/// True if every room is reachable from room 0 through doors.
pub fn rooms_connected(plan: &Plan) -> bool {
    let n = plan.rooms.len();
    let mut seen = vec![false; n];
    let mut stack = vec![0usize];
    seen[0] = true;
    while let Some(r) = stack.pop() {
        for d in &plan.doors {
            for (a, b) in [(d.rooms[0], d.rooms[1]), (d.rooms[1], d.rooms[0])] {
                if a == r && !seen[b] {
                    seen[b] = true;
                    stack.push(b);
                }
            }
        }
    }
    seen.into_iter().all(|s| s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn every_plan_is_connected_with_rooms_of_minimum_size() {
        for seed in 0..200u64 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let (w, d) = (rng.random_range(6.0..25.0f32), rng.random_range(6.0..25.0f32));
            let n = rng.random_range(3..=14);
            let plan = make_plan(&mut rng, w, d, n);
            assert!(plan.rooms.len() >= 3.min(n), "seed {seed}: {} rooms", plan.rooms.len());
            assert!(rooms_connected(&plan), "seed {seed}");
            let area: f32 = plan.rooms.iter().map(Rect::area).sum();
            assert!((area - w * d).abs() < 1e-2 * w * d, "rooms tile the footprint");
            for r in &plan.rooms {
                assert!(r.width() >= MIN_ROOM - 1e-3 && r.depth() >= MIN_ROOM - 1e-3, "seed {seed}: {r:?}");
            }
        }
    }
}
