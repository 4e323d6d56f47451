//! The generation config ([`GenerateConfig`]): everything that determines a dataset's content,
//! recorded in its `manifest.json` (`config`) and read back by every stage that uses the data —
//! `ovexp-data generate` makes datasets with it, `ovexp-train fit` records it beside a run
//! (`data_generation`), `ovexp-eval` runs its agents with the same agent, camera, map and
//! explorer settings.

use serde::{Deserialize, Serialize};

use crate::mapping::MapConfig;
use crate::plan::ExploreConfig;
use crate::sim::AgentConfig;
use crate::sim::sensor::CameraConfig;
use crate::{Error, Result};

/// Everything that determines a dataset's content. Defaults are the paper's / PEANUT's values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GenerateConfig {
    pub seed: u64,
    pub episodes_per_scene: usize,
    /// Episode length (PEANUT `max_episode_length 500`).
    pub steps: usize,
    /// Snapshot interval (PEANUT `save_steps = range(25, 525, 25)`).
    pub snapshot_every: usize,
    /// Inputs are the snapshots up to this step (the first half, PEANUT `t_idx ∈ 0..9`).
    pub inputs_until: usize,
    /// Input snapshots with fewer explored cells are skipped (PEANUT: 4000).
    pub min_explored_cells: usize,
    /// Fraction of scenes without a split folder that go to `val`.
    pub val_fraction: f32,
    pub zstd_level: i32,
    pub voxel_size: f32,
    pub agent: AgentConfig,
    pub camera: CameraConfig,
    pub map: MapConfig,
    pub explore: ExploreConfig,
}

impl Default for GenerateConfig {
    fn default() -> Self {
        GenerateConfig {
            seed: 0,
            episodes_per_scene: 10,
            steps: 500,
            snapshot_every: 25,
            inputs_until: 250,
            min_explored_cells: 4000,
            val_fraction: 0.2,
            zstd_level: 3,
            voxel_size: 0.05,
            agent: AgentConfig::default(),
            camera: CameraConfig::default(),
            map: MapConfig::default(),
            explore: ExploreConfig::default(),
        }
    }
}

impl GenerateConfig {
    /// Rejects values that cannot work, naming the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: String| Err(Error::Config(m));
        if self.episodes_per_scene == 0 {
            return bad("episodes_per_scene must be at least 1".into());
        }
        if self.snapshot_every == 0 || self.steps < self.snapshot_every {
            return bad(format!("snapshot_every ({}) must be in 1..=steps ({})", self.snapshot_every, self.steps));
        }
        if self.inputs_until > self.steps {
            return bad(format!("inputs_until ({}) exceeds steps ({})", self.inputs_until, self.steps));
        }
        if !(self.map.size >= 16 && self.map.size <= 4096) || !(self.map.cell > 0.0) {
            return bad(format!("map size {} / cell {} m are not usable", self.map.size, self.map.cell));
        }
        if self.map.size % crate::plan::CELLS != 0 {
            return bad(format!("map size {} must be a multiple of the planning grid's {} cells", self.map.size, crate::plan::CELLS));
        }
        self.explore.validate().map_err(Error::Config)?;
        if self.camera.width == 0 || self.camera.height == 0 || !(self.camera.hfov_degrees > 1.0 && self.camera.hfov_degrees < 179.0) {
            return bad("camera width/height must be positive and hfov_degrees in (1, 179)".into());
        }
        if !(0.0..=1.0).contains(&self.val_fraction) {
            return bad(format!("val_fraction {} is outside [0, 1]", self.val_fraction));
        }
        if !(1..=22).contains(&self.zstd_level) {
            return bad(format!("zstd_level {} is outside 1..=22", self.zstd_level));
        }
        Ok(())
    }

    /// Steps whose snapshot is stored: inputs (multiples of `snapshot_every` up to
    /// `inputs_until`) and the final step.
    pub fn snapshot_steps(&self) -> Vec<u32> {
        let mut v: Vec<u32> = (1..=self.inputs_until / self.snapshot_every).map(|k| (k * self.snapshot_every) as u32).collect();
        v.push(self.steps as u32);
        v
    }
}
