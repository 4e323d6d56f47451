//! Which room (HM3DSem region) each floor column of a scene belongs to: the regions of the
//! instances named `floor` on the lowest floor, as a 2D grid in the world's `x`–`z` plane at
//! the voxel size. Procedural houses have one floor instance per room; real HM3DSem scenes
//! label floors per region too.

use std::collections::HashMap;

use super::Scene;
use crate::mapping::MapFrame;

/// Region id per floor column (`-1` where no floor instance lies).
#[derive(Debug, Clone, PartialEq)]
pub struct RegionGrid {
    /// World `(x, z)` of the grid's corner (m).
    pub origin: [f32; 2],
    /// Column side (m).
    pub size: f32,
    /// Columns along `x` and `z`.
    pub dims: [usize; 2],
    /// Row-major over `z` then `x`.
    pub region: Vec<i16>,
}

impl RegionGrid {
    /// The floor regions of `scene`'s lowest floor.
    pub fn of(scene: &Scene) -> Self {
        let floor_region: HashMap<u16, i16> = scene.objects.iter().filter(|o| o.raw_name == "floor").map(|o| (o.id, o.region.clamp(-1, i16::MAX as i32) as i16)).collect();
        let g = &scene.grid;
        let level = (((scene.lowest_floor() - g.origin[1]) / g.size).floor().max(0.0) as usize).min(g.dims[1].saturating_sub(1));
        let (lo, hi) = (level.saturating_sub(3), (level + 3).min(g.dims[1]));
        let mut region = vec![-1i16; g.dims[0] * g.dims[2]];
        for z in 0..g.dims[2] {
            for x in 0..g.dims[0] {
                if let Some(&r) = g.column(x, z)[lo..hi].iter().find_map(|v| floor_region.get(v)) {
                    region[z * g.dims[0] + x] = r;
                }
            }
        }
        RegionGrid { origin: [g.origin[0], g.origin[2]], size: g.size, dims: [g.dims[0], g.dims[2]], region }
    }

    /// The region at world point `(x, z)` (`-1` off the floor).
    #[inline]
    pub fn at(&self, x: f32, z: f32) -> i16 {
        let (cx, cz) = (((x - self.origin[0]) / self.size).floor(), ((z - self.origin[1]) / self.size).floor());
        if cx < 0.0 || cz < 0.0 || cx as usize >= self.dims[0] || cz as usize >= self.dims[1] {
            return -1;
        }
        self.region[cz as usize * self.dims[0] + cx as usize]
    }

    /// The region of every cell of `frame` (at the cell's centre), row-major.
    pub fn raster(&self, frame: MapFrame) -> Vec<i16> {
        let m = frame.size;
        let half = m as f32 / 2.0;
        (0..m * m)
            .map(|i| {
                let (r, c) = ((i / m) as f32, (i % m) as f32);
                self.at(frame.center_x + (c + 0.5 - half) * frame.cell, frame.center_z + (r + 0.5 - half) * frame.cell)
            })
            .collect()
    }

    /// `(x, z, region)` of the centre of every floor column.
    pub fn columns(&self) -> Vec<(f32, f32, i32)> {
        let mut out = Vec::new();
        for (i, &r) in self.region.iter().enumerate().filter(|(_, r)| **r >= 0) {
            let (z, x) = (i / self.dims[0], i % self.dims[0]);
            out.push((self.origin[0] + (x as f32 + 0.5) * self.size, self.origin[1] + (z as f32 + 0.5) * self.size, r as i32));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::vocab::Vocabulary;

    #[test]
    fn the_regions_of_a_procedural_house_fill_their_room_rectangles() {
        let v = Vocabulary::embedded();
        let house = crate::synth::generate(7, 0, v);
        let dir = tempfile::tempdir().unwrap();
        let scene_dir = house.write(dir.path()).unwrap();
        let src = crate::scene::source::discover(&scene_dir).unwrap().into_iter().next().unwrap();
        let scene = crate::scene::load(&src, v, &Default::default()).unwrap();
        let grid = RegionGrid::of(&scene);
        let columns = grid.columns();
        let g = grid.size;
        for room in &house.rooms {
            let r = &room.rect;
            assert_eq!(grid.at(0.5 * (r.x0 + r.x1), 0.5 * (r.z0 + r.z1)), room.region as i16, "room {} centre", room.region);
            let mine: Vec<_> = columns.iter().filter(|c| c.2 == room.region).collect();
            let area = (r.x1 - r.x0) * (r.z1 - r.z0);
            assert!((mine.len() as f32 * g * g - area).abs() < 0.1 * area, "room {}: {} columns for {area} m²", room.region, mine.len());
            assert!(mine.iter().all(|c| c.0 > r.x0 - g && c.0 < r.x1 + g && c.1 > r.z0 - g && c.1 < r.z1 + g), "room {}", room.region);
        }
        assert_eq!(grid.at(house.footprint.x0 - 5.0, house.footprint.z0), -1);
        // a map frame over the house reads the same regions at its cells' centres
        let frame = MapFrame { center_x: 0.5 * (house.footprint.x0 + house.footprint.x1), center_z: 0.5 * (house.footprint.z0 + house.footprint.z1), size: 400, cell: 0.05 };
        let raster = grid.raster(frame);
        for room in &house.rooms {
            let (cx, cz) = (0.5 * (room.rect.x0 + room.rect.x1), 0.5 * (room.rect.z0 + room.rect.z1));
            assert_eq!(raster[frame.cell_of(cx, cz).unwrap() as usize], room.region as i16);
        }
    }
}
