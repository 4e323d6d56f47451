//! Furniture: what each category looks like (size, mounting) and where it goes in a room.
//!
//! Sizes and mounting heights are typical real-world values (beds ~0.5 m high, tables 0.75 m,
//! wall TVs centred at ~1.2 m, ceiling lamps under the ceiling). Floor furniture never overlaps,
//! keeps door openings clear, and is only accepted if every door of the room stays connected for
//! a 0.18 m-radius agent and the new object can still be walked up to.

use rand::RngExt;
use rand_chacha::ChaCha8Rng;

use super::plan::Rect;
use crate::scene::Aabb;

/// How an object is mounted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mount {
    /// Stands on the floor; `wall`: backed against a wall.
    Floor { wall: bool },
    /// Hangs on a wall, centred at this height.
    Wall { center: f32 },
    /// Hangs from the ceiling.
    Ceiling,
    /// Sits on top of another piece of furniture (floor if none fits).
    Surface,
}

/// Geometry recipe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Form {
    Block,
    /// Top slab and four legs.
    Table,
    /// Seat, back and legs.
    Chair,
}

/// A category's shape: `size` = (width along the wall, depth, height) in metres.
#[derive(Debug, Clone, Copy)]
pub struct Shape {
    pub size: [f32; 3],
    pub mount: Mount,
    pub form: Form,
    /// Other objects may be put on top.
    pub support: bool,
}

const fn s(w: f32, d: f32, h: f32, mount: Mount, form: Form, support: bool) -> Shape {
    Shape { size: [w, d, h], mount, form, support }
}
const FLOOR: Mount = Mount::Floor { wall: false };
const BACKED: Mount = Mount::Floor { wall: true };
use Form::{Block, Chair, Table};

/// Shape for a category name (with its mpcat40 class as a fallback).
pub fn shape_for(name: &str, mpcat40: &str) -> Shape {
    let exact = match name {
        "chair" => Some(s(0.5, 0.5, 0.9, FLOOR, Chair, false)),
        "sofa" => Some(s(2.0, 0.9, 0.85, BACKED, Block, true)),
        "bed" => Some(s(1.6, 2.0, 0.55, BACKED, Block, true)),
        "toilet" => Some(s(0.4, 0.65, 0.75, BACKED, Block, false)),
        "plant" | "decorative plant" => Some(s(0.45, 0.45, 0.9, FLOOR, Block, false)),
        "tv_monitor" => Some(s(1.1, 0.08, 0.65, Mount::Wall { center: 1.2 }, Block, false)),
        "picture" | "painting" | "photo" | "wall hanging decoration" | "board" | "art frame" | "frame" | "photo mount" => {
            Some(s(0.6, 0.04, 0.5, Mount::Wall { center: 1.55 }, Block, false))
        }
        "mirror" => Some(s(0.6, 0.04, 0.9, Mount::Wall { center: 1.45 }, Block, false)),
        "clock" => Some(s(0.35, 0.05, 0.35, Mount::Wall { center: 1.9 }, Block, false)),
        "pillow" | "cushion" => Some(s(0.5, 0.35, 0.15, Mount::Surface, Block, false)),
        "blanket" => Some(s(0.8, 0.6, 0.06, Mount::Surface, Block, false)),
        "lamp" | "table lamp" | "bedside lamp" => Some(s(0.3, 0.3, 0.5, Mount::Surface, Block, false)),
        "ceiling lamp" | "light fixture" | "ceiling fan" => Some(s(0.5, 0.5, 0.25, Mount::Ceiling, Block, false)),
        "ceiling vent" | "vent" | "air vent" | "ventilation" | "smoke detector" | "fire alarm" | "sensor" | "alarm" => {
            Some(s(0.3, 0.3, 0.06, Mount::Ceiling, Block, false))
        }
        "wall lamp" => Some(s(0.25, 0.2, 0.3, Mount::Wall { center: 1.8 }, Block, false)),
        "cabinet" | "bathroom cabinet" | "sink cabinet" => Some(s(0.8, 0.45, 0.85, BACKED, Block, true)),
        "kitchen cabinet" | "kitchen lower cabinet" | "kitchen counter" => Some(s(1.2, 0.6, 0.9, BACKED, Block, true)),
        "shelf" | "rack" | "shelving" => Some(s(0.9, 0.35, 1.8, BACKED, Block, true)),
        "table" | "desk" | "coffee table" | "side table" => Some(match name {
            "coffee table" => s(1.0, 0.6, 0.45, FLOOR, Table, true),
            "side table" => s(0.5, 0.5, 0.6, BACKED, Table, true),
            "desk" => s(1.3, 0.7, 0.75, BACKED, Table, true),
            _ => s(1.4, 0.85, 0.75, FLOOR, Table, true),
        }),
        "nightstand" => Some(s(0.5, 0.4, 0.55, BACKED, Block, true)),
        "dresser" | "chest of drawers" => Some(s(1.0, 0.5, 0.85, BACKED, Block, true)),
        "wardrobe" => Some(s(1.2, 0.6, 2.0, BACKED, Block, false)),
        "curtain" | "window curtain" => Some(s(1.4, 0.08, 2.2, Mount::Wall { center: 1.25 }, Block, false)),
        "blinds" => Some(s(1.0, 0.05, 1.2, Mount::Wall { center: 1.5 }, Block, false)),
        "curtain rod" | "towel bar" => Some(s(1.0, 0.06, 0.04, Mount::Wall { center: 1.6 }, Block, false)),
        "towel" => Some(s(0.5, 0.05, 0.7, Mount::Wall { center: 1.1 }, Block, false)),
        "sink" | "washbasin" => Some(s(0.6, 0.45, 0.2, Mount::Wall { center: 0.8 }, Block, false)),
        "tap" | "faucet" => Some(s(0.1, 0.15, 0.2, Mount::Wall { center: 1.0 }, Block, false)),
        "toilet paper" => Some(s(0.12, 0.12, 0.12, Mount::Wall { center: 0.7 }, Block, false)),
        "radiator" | "heater" => Some(s(1.0, 0.1, 0.6, Mount::Wall { center: 0.45 }, Block, false)),
        "pipe" => Some(s(0.08, 0.08, 1.5, Mount::Wall { center: 1.0 }, Block, false)),
        "bathtub" => Some(s(1.7, 0.75, 0.55, BACKED, Block, false)),
        "refrigerator" => Some(s(0.8, 0.7, 1.8, BACKED, Block, false)),
        "washing machine" | "dishwasher" | "oven" => Some(s(0.6, 0.6, 0.85, BACKED, Block, true)),
        "microwave" | "coffee machine" | "kitchen appliance" => Some(s(0.5, 0.4, 0.3, Mount::Surface, Block, false)),
        "stool" => Some(s(0.4, 0.4, 0.65, FLOOR, Block, false)),
        "bench" => Some(s(1.2, 0.4, 0.45, BACKED, Block, true)),
        "fireplace" => Some(s(1.3, 0.45, 1.05, BACKED, Block, true)),
        "trash can" | "bin" | "bucket" => Some(s(0.3, 0.3, 0.45, BACKED, Block, false)),
        "basket" | "basket of something" | "storage box" | "cardboard box" | "box" => Some(s(0.45, 0.35, 0.35, BACKED, Block, false)),
        "bag" => Some(s(0.4, 0.2, 0.4, BACKED, Block, false)),
        "shoe" => Some(s(0.3, 0.12, 0.12, BACKED, Block, false)),
        "speaker" => Some(s(0.3, 0.3, 0.9, BACKED, Block, false)),
        "fan" => Some(s(0.4, 0.4, 1.1, FLOOR, Block, false)),
        "hanger" | "hanging clothes" => Some(s(0.5, 0.1, 0.9, Mount::Wall { center: 1.4 }, Block, false)),
        "door knob" => Some(s(0.08, 0.08, 0.08, Mount::Wall { center: 1.0 }, Block, false)),
        "cabinet door" => Some(s(0.45, 0.03, 0.7, Mount::Wall { center: 1.7 }, Block, false)),
        "drawer" => Some(s(0.5, 0.45, 0.25, BACKED, Block, true)),
        "wall electronics" | "telephone" => Some(s(0.2, 0.1, 0.2, Mount::Wall { center: 1.3 }, Block, false)),
        "toilet brush" => Some(s(0.12, 0.12, 0.4, BACKED, Block, false)),
        _ => None,
    };
    exact.unwrap_or_else(|| match mpcat40 {
        "chair" | "seating" => s(0.55, 0.55, 0.85, FLOOR, Chair, false),
        "sofa" => s(1.8, 0.9, 0.85, BACKED, Block, true),
        "table" => s(1.2, 0.8, 0.75, FLOOR, Table, true),
        "cabinet" | "chest_of_drawers" | "furniture" => s(0.9, 0.5, 0.85, BACKED, Block, true),
        "shelving" => s(0.9, 0.35, 1.8, BACKED, Block, true),
        "counter" => s(1.5, 0.6, 0.9, BACKED, Block, true),
        "appliances" => s(0.6, 0.6, 0.85, BACKED, Block, true),
        "picture" | "board_panel" | "mirror" => s(0.6, 0.04, 0.5, Mount::Wall { center: 1.5 }, Block, false),
        "curtain" | "blinds" | "towel" => s(0.8, 0.06, 1.0, Mount::Wall { center: 1.4 }, Block, false),
        "lighting" => s(0.4, 0.4, 0.25, Mount::Ceiling, Block, false),
        "bathtub" => s(1.7, 0.75, 0.55, BACKED, Block, false),
        "shower" => s(0.9, 0.9, 2.0, BACKED, Block, false),
        "stool" => s(0.4, 0.4, 0.65, FLOOR, Block, false),
        "gym_equipment" => s(1.4, 0.7, 1.1, FLOOR, Block, false),
        "fireplace" => s(1.3, 0.45, 1.05, BACKED, Block, true),
        "sink" => s(0.6, 0.45, 0.2, Mount::Wall { center: 0.8 }, Block, false),
        "bed" => s(1.6, 2.0, 0.55, BACKED, Block, true),
        "plant" => s(0.4, 0.4, 0.8, FLOOR, Block, false),
        "tv_monitor" => s(0.6, 0.2, 0.45, Mount::Surface, Block, false),
        "cushion" | "clothes" => s(0.45, 0.35, 0.15, Mount::Surface, Block, false),
        _ => s(0.25, 0.2, 0.25, Mount::Surface, Block, false), // objects / misc: small things
    })
}

/// One object to place.
#[derive(Debug, Clone)]
pub struct Request {
    /// Index into the caller's list of wanted objects.
    pub tag: usize,
    pub shape: Shape,
}

/// A placed object: boxes in world coordinates.
#[derive(Debug, Clone)]
pub struct Placement {
    pub tag: usize,
    pub boxes: Vec<Aabb>,
}

/// An agent's radius for reachability checks (ObjectNav HM3D, m).
/// Clearance of the lanes kept free between doors and to every footprint: the agent radius (0.18 m) plus
/// a margin, so passages are at least 0.6 m wide (a lane barely wider than the agent, which a
/// 0.25 m-step, 30°-turn agent cannot follow, trapped explorers in a tenth of the episodes).
const LANE_CLEARANCE: f32 = 0.3;
const CELL: f32 = 0.1;

/// The room being furnished.
pub struct RoomSpace<'a> {
    /// Interior (inside the walls).
    pub interior: Rect,
    pub height: f32,
    /// Door openings of this room as points on its boundary (x, z) with widths.
    pub doors: &'a [([f32; 2], f32)],
}

struct Footprint {
    rect: Rect,
    top: f32,
    support: bool,
    /// occupied rectangles on top (for surface objects)
    on_top: Vec<Rect>,
}

/// Places `requests` in `room` (largest floor items first), around the boxes in `existing`
/// (furniture placed earlier). Objects that do not fit are left out.
pub fn furnish(rng: &mut ChaCha8Rng, room: &RoomSpace, existing: &[Aabb], requests: &[Request]) -> Vec<Placement> {
    let mut order: Vec<&Request> = requests.iter().collect();
    let rank = |r: &Request| match r.shape.mount {
        Mount::Floor { .. } => 0,
        Mount::Wall { .. } => 1,
        Mount::Ceiling => 2,
        Mount::Surface => 3,
    };
    order.sort_by(|a, b| {
        rank(a).cmp(&rank(b)).then((b.shape.size[0] * b.shape.size[1]).total_cmp(&(a.shape.size[0] * a.shape.size[1]))).then(a.tag.cmp(&b.tag))
    });
    let r = room.interior;
    // Door keep-out zones: the opening plus 0.1 m each side, 0.8 m deep into the room.
    let keep_out: Vec<Rect> = room
        .doors
        .iter()
        .map(|&([x, z], w)| {
            let h = w / 2.0 + 0.1;
            let (dx0, dx1, dz0, dz1) = (x - r.x0, r.x1 - x, z - r.z0, r.z1 - z);
            let m = dx0.abs().min(dx1.abs()).min(dz0.abs()).min(dz1.abs());
            if m == dz0.abs() {
                Rect { x0: x - h, z0: r.z0 - 0.2, x1: x + h, z1: r.z0 + 0.8 }
            } else if m == dz1.abs() {
                Rect { x0: x - h, z0: r.z1 - 0.8, x1: x + h, z1: r.z1 + 0.2 }
            } else if m == dx0.abs() {
                Rect { x0: r.x0 - 0.2, z0: z - h, x1: r.x0 + 0.8, z1: z + h }
            } else {
                Rect { x0: r.x1 - 0.8, z0: z - h, x1: r.x1 + 0.2, z1: z + h }
            }
        })
        .collect();
    let mut floor: Vec<Footprint> = existing
        .iter()
        .filter(|b| b.min[1] <= 0.01)
        .map(|b| Footprint { rect: Rect { x0: b.min[0], z0: b.min[2], x1: b.max[0], z1: b.max[2] }, top: b.max[1], support: false, on_top: vec![] })
        .collect();
    let mut wall_items: Vec<(usize, f32, f32, f32, f32)> = Vec::new(); // (side, lo, hi, y0, y1)
    let mut ceiling: Vec<Rect> = Vec::new();
    // Everything placed so far, for 3D clearance of wall, ceiling and surface items.
    let mut solids: Vec<Aabb> = existing.to_vec();
    let mut out = Vec::new();
    for req in order {
        let [w0, d0, h0] = req.shape.size;
        let jitter = rng.random_range(0.85..1.15f32);
        let (w, d, h) = (w0 * jitter, d0 * jitter, h0 * rng.random_range(0.92..1.08f32));
        let placed = match req.shape.mount {
            Mount::Floor { wall } => place_floor(rng, room, &keep_out, &mut floor, w, d, h, wall, req.shape.support)
                .map(|rect| shape_boxes(req.shape.form, rect, 0.0, h)),
            Mount::Wall { center } => place_wall(rng, room, &mut wall_items, &solids, w, d, h, center).map(|b| vec![b]),
            Mount::Ceiling => {
                let mut found = None;
                for _ in 0..20 {
                    let Some(rect) = random_rect(rng, &r.shrink(0.3), w, d) else { break };
                    let b = Aabb { min: [rect.x0, room.height - h, rect.z0], max: [rect.x1, room.height - 0.005, rect.z1] };
                    if ceiling.iter().all(|c| !c.overlaps(&rect)) && !hits(&solids, &b) {
                        ceiling.push(rect);
                        found = Some(vec![b]);
                        break;
                    }
                }
                found
            }
            Mount::Surface => place_on_surface(rng, &mut floor, &solids, w, d, h).or_else(|| {
                place_floor(rng, room, &keep_out, &mut floor, w, d, h, true, false).map(|rect| vec![Aabb { min: [rect.x0, 0.0, rect.z0], max: [rect.x1, h, rect.z1] }])
            }),
        };
        if let Some(boxes) = placed {
            solids.extend(boxes.iter().copied());
            out.push(Placement { tag: req.tag, boxes });
        }
    }
    out.sort_by_key(|p| p.tag);
    out
}

/// True if `b` intersects any of `solids` (open boxes: touching is fine).
fn hits(solids: &[Aabb], b: &Aabb) -> bool {
    solids.iter().any(|s| (0..3).all(|k| s.min[k] < b.max[k] && b.min[k] < s.max[k]))
}

fn random_rect(rng: &mut ChaCha8Rng, area: &Rect, w: f32, d: f32) -> Option<Rect> {
    if area.width() < w || area.depth() < d {
        return None;
    }
    let x = rng.random_range(area.x0..=area.x1 - w);
    let z = rng.random_range(area.z0..=area.z1 - d);
    Some(Rect { x0: x, z0: z, x1: x + w, z1: z + d })
}

#[allow(clippy::too_many_arguments)]
fn place_floor(
    rng: &mut ChaCha8Rng,
    room: &RoomSpace,
    keep_out: &[Rect],
    floor: &mut Vec<Footprint>,
    w: f32,
    d: f32,
    h: f32,
    backed: bool,
    support: bool,
) -> Option<Rect> {
    let r = room.interior;
    for _ in 0..40 {
        let rect = if backed {
            // back against a random wall; depth axis perpendicular to it
            let side = rng.random_range(0..4);
            let gap = 0.02;
            match side {
                0 | 1 => {
                    if r.width() < w + 0.1 {
                        continue;
                    }
                    let x = rng.random_range(r.x0 + 0.05..=r.x1 - w - 0.05);
                    let z = if side == 0 { r.z0 + gap } else { r.z1 - gap - d };
                    Rect { x0: x, z0: z, x1: x + w, z1: z + d }
                }
                _ => {
                    if r.depth() < w + 0.1 {
                        continue;
                    }
                    let z = rng.random_range(r.z0 + 0.05..=r.z1 - w - 0.05);
                    let x = if side == 2 { r.x0 + gap } else { r.x1 - gap - d };
                    Rect { x0: x, z0: z, x1: x + d, z1: z + w }
                }
            }
        } else {
            let (ww, dd) = if rng.random_bool(0.5) { (w, d) } else { (d, w) };
            match random_rect(rng, &r.shrink(0.45), ww, dd) {
                Some(x) => x,
                None => continue,
            }
        };
        if !(rect.x0 >= r.x0 && rect.x1 <= r.x1 && rect.z0 >= r.z0 && rect.z1 <= r.z1) {
            continue;
        }
        let grown = rect.shrink(-0.05);
        if keep_out.iter().any(|k| k.overlaps(&rect)) || floor.iter().any(|f| f.rect.overlaps(&grown)) {
            continue;
        }
        floor.push(Footprint { rect, top: h, support, on_top: vec![] });
        if room_navigable(room, floor) {
            return Some(rect);
        }
        floor.pop();
    }
    None
}

/// Every door reachable from the first and every footprint reachable (a free cell within 0.6 m).
fn room_navigable(room: &RoomSpace, floor: &[Footprint]) -> bool {
    let r = room.interior;
    let nx = (r.width() / CELL).ceil() as usize;
    let nz = (r.depth() / CELL).ceil() as usize;
    let centre = |i: usize, j: usize| (r.x0 + (i as f32 + 0.5) * CELL, r.z0 + (j as f32 + 0.5) * CELL);
    let free: Vec<bool> = (0..nz)
        .flat_map(|j| (0..nx).map(move |i| (i, j)))
        .map(|(i, j)| {
            let (x, z) = centre(i, j);
            x - r.x0 > LANE_CLEARANCE && r.x1 - x > LANE_CLEARANCE && z - r.z0 > LANE_CLEARANCE && r.z1 - z > LANE_CLEARANCE
                && floor.iter().all(|f| f.rect.distance(x, z) > LANE_CLEARANCE)
        })
        .collect();
    let cell_near = |x: f32, z: f32| -> Option<usize> {
        // nearest free cell to a door point, within 0.5 m
        let mut best = None;
        let mut bd = 0.5f32;
        for j in 0..nz {
            for i in 0..nx {
                if !free[j * nx + i] {
                    continue;
                }
                let (cx, cz) = centre(i, j);
                let dd = ((cx - x).powi(2) + (cz - z).powi(2)).sqrt();
                if dd < bd {
                    bd = dd;
                    best = Some(j * nx + i);
                }
            }
        }
        best
    };
    let starts: Vec<Option<usize>> = room.doors.iter().map(|&([x, z], _)| cell_near(x, z)).collect();
    let seed = match starts.first() {
        Some(Some(s)) => *s,
        Some(None) => return false,
        None => match free.iter().position(|&f| f) {
            Some(s) => s,
            None => return false,
        },
    };
    let mut seen = vec![false; free.len()];
    let mut stack = vec![seed];
    seen[seed] = true;
    while let Some(c) = stack.pop() {
        let (i, j) = (c % nx, c / nx);
        let mut visit = |ii: usize, jj: usize| {
            let k = jj * nx + ii;
            if free[k] && !seen[k] {
                seen[k] = true;
                stack.push(k);
            }
        };
        if i > 0 {
            visit(i - 1, j);
        }
        if i + 1 < nx {
            visit(i + 1, j);
        }
        if j > 0 {
            visit(i, j - 1);
        }
        if j + 1 < nz {
            visit(i, j + 1);
        }
    }
    if starts.iter().any(|s| !matches!(s, Some(k) if seen[*k])) {
        return false;
    }
    floor.iter().all(|f| {
        (0..nz).any(|j| {
            (0..nx).any(|i| {
                let (x, z) = centre(i, j);
                seen[j * nx + i] && f.rect.distance(x, z) < 0.6
            })
        })
    })
}

fn place_wall(
    rng: &mut ChaCha8Rng,
    room: &RoomSpace,
    items: &mut Vec<(usize, f32, f32, f32, f32)>,
    solids: &[Aabb],
    w: f32,
    d: f32,
    h: f32,
    center: f32,
) -> Option<Aabb> {
    let r = room.interior;
    let y0 = (center - h / 2.0).max(0.05);
    let y1 = (y0 + h).min(room.height - 0.05);
    for _ in 0..30 {
        let side = rng.random_range(0..4usize);
        let (lo, hi) = if side < 2 { (r.x0, r.x1) } else { (r.z0, r.z1) };
        if hi - lo < w + 0.2 {
            continue;
        }
        let a = rng.random_range(lo + 0.1..=hi - w - 0.1);
        let b = a + w;
        // keep clear of door openings on this side
        let blocked_by_door = room.doors.iter().any(|&([x, z], dw)| {
            let on_side = match side {
                0 => (z - r.z0).abs() < 0.2,
                1 => (z - r.z1).abs() < 0.2,
                2 => (x - r.x0).abs() < 0.2,
                _ => (x - r.x1).abs() < 0.2,
            };
            let c = if side < 2 { x } else { z };
            on_side && a < c + dw / 2.0 + 0.15 && c - dw / 2.0 - 0.15 < b
        });
        if blocked_by_door || items.iter().any(|&(s, l, hh, u0, u1)| s == side && a < hh + 0.05 && l - 0.05 < b && y0 < u1 && u0 < y1) {
            continue;
        }
        let bx = match side {
            0 => Aabb { min: [a, y0, r.z0 + 0.005], max: [b, y1, r.z0 + 0.005 + d] },
            1 => Aabb { min: [a, y0, r.z1 - 0.005 - d], max: [b, y1, r.z1 - 0.005] },
            2 => Aabb { min: [r.x0 + 0.005, y0, a], max: [r.x0 + 0.005 + d, y1, b] },
            _ => Aabb { min: [r.x1 - 0.005 - d, y0, a], max: [r.x1 - 0.005, y1, b] },
        };
        if hits(solids, &bx) {
            continue;
        }
        items.push((side, a, b, y0, y1));
        return Some(bx);
    }
    None
}

fn place_on_surface(rng: &mut ChaCha8Rng, floor: &mut [Footprint], solids: &[Aabb], w: f32, d: f32, h: f32) -> Option<Vec<Aabb>> {
    let candidates: Vec<usize> = (0..floor.len()).filter(|&i| floor[i].support).collect();
    for _ in 0..12 {
        if candidates.is_empty() {
            return None;
        }
        let f = &mut floor[candidates[rng.random_range(0..candidates.len())]];
        let (ww, dd) = if rng.random_bool(0.5) { (w, d) } else { (d, w) };
        let Some(rect) = random_rect(rng, &f.rect.shrink(0.03), ww, dd) else { continue };
        let y = f.top + 0.005;
        let b = Aabb { min: [rect.x0, y, rect.z0], max: [rect.x1, y + h, rect.z1] };
        if f.on_top.iter().any(|o| o.overlaps(&rect)) || hits(solids, &b) {
            continue;
        }
        f.on_top.push(rect);
        return Some(vec![b]);
    }
    None
}

/// The boxes of a piece of furniture with footprint `r` from height `y0` to `y0 + h`.
fn shape_boxes(form: Form, r: Rect, y0: f32, h: f32) -> Vec<Aabb> {
    let b = |x0: f32, z0: f32, x1: f32, z1: f32, ya: f32, yb: f32| Aabb { min: [x0, y0 + ya, z0], max: [x1, y0 + yb, z1] };
    let leg = 0.05f32;
    let legs = |top: f32| {
        vec![
            b(r.x0, r.z0, r.x0 + leg, r.z0 + leg, 0.0, top),
            b(r.x1 - leg, r.z0, r.x1, r.z0 + leg, 0.0, top),
            b(r.x0, r.z1 - leg, r.x0 + leg, r.z1, 0.0, top),
            b(r.x1 - leg, r.z1 - leg, r.x1, r.z1, 0.0, top),
        ]
    };
    match form {
        Form::Block => vec![b(r.x0, r.z0, r.x1, r.z1, 0.0, h)],
        Form::Table => {
            let mut v = legs(h - 0.04);
            v.push(b(r.x0, r.z0, r.x1, r.z1, h - 0.04, h));
            v
        }
        Form::Chair => {
            let seat = 0.47f32.min(h * 0.55);
            let mut v = legs(seat - 0.05);
            v.push(b(r.x0, r.z0, r.x1, r.z1, seat - 0.05, seat));
            // backrest along the z1 side
            v.push(b(r.x0, r.z1 - 0.06, r.x1, r.z1, seat, h));
            v
        }
    }
}
