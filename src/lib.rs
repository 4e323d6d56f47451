//! # ovexp — open-vocabulary object-goal exploration without Habitat
//!
//! A Rust toolkit implementing OVExp (Wei et al., "OVExp: Open Vocabulary Exploration for
//! Object-Oriented Navigation"): a goal predictor that reads a top-down semantic map and a goal
//! embedding and predicts where the goal object probably is.
//!
//! The crate is organised as one module per pipeline stage, each with a small public API. A stage
//! uses only the stages before it (scene → sim → mapping → plan → store → embed → model → train →
//! eval, the shared utilities below them all; `tests/it/layering.rs` checks it):
//!
//! | module | owns |
//! |---|---|
//! | [`scene`] | indoor scenes as labelled 5 cm voxels: HM3DSem `.semantic.{glb,txt}` reader |
//! | [`vocab`] | the training vocabulary (92 HM3DSem categories + `other`) and goal splits |
//! | [`synth`] | procedural HM3DSem-style houses written in HM3DSem format |
//! | [`sim`] | navigable grid, discrete actions, depth sensor, geodesics |
//! | [`mapping`] | categorical semantic maps (SemExp/PEANUT procedure) |
//! | [`plan`] | planning on the agent's own map: planning grid, navigator, Eq. 6 goals, the explorer |
//! | [`store`] | compressed map records, shards, manifest, random-access dataset reader |
//! | [`factory`] | `ovexp-data generate`: exploration episodes → dataset folder |
//! | [`embed`] | text encoders (MiniLM, CLIP) in burn, embedding tables, language maps (Eq. 1, 2), crops |
//! | [`model`] | the goal predictor in burn (PyTorch names), safetensors checkpoints |
//! | [`train`] | `ovexp-train fit`: samples, augmentation, BCE + AdamW + cosine schedule |
//! | [`metrics`] | average precision and the seeded cluster-bootstrap intervals, shared by train and eval |
//! | [`eval`] | `ovexp-eval`: offline goal ranking and closed-loop ObjectNav against FBE, with intervals; studies of methods and settings |
//! | [`inspect`] | scene summaries and top-down renders (`ovexp-data inspect`) |
//! | [`render`] | small raster helpers shared by every PNG the toolkit writes |
//! | [`io`] | atomic file writes (temporary file + fsync + rename), seeds, progress bars |
//! | [`cli`] | what the three binaries share: `--threads`, `--vocab`, value enums, the exit-code table |
//!
//! Axis convention (fixed once, used everywhere): every coordinate handed out by this crate is in
//! the **Habitat world frame**, metres, +Y up. HM3DSem GLBs store Z-up data; the reader converts
//! mesh coordinates `(x, y, z)` to world `(x, z, -y)` after applying node transforms
//! (see [`scene::mesh_to_world`]).

pub mod cli;
pub mod embed;
pub mod error;
pub mod eval;
pub mod factory;
pub mod inspect;
pub mod io;
pub mod mapping;
pub mod metrics;
pub mod model;
pub mod plan;
pub mod render;
pub mod scene;
pub mod sim;
pub mod store;
pub mod synth;
pub mod train;
pub mod vocab;

pub use error::{Error, Result};
