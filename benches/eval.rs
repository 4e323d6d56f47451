//! Closed-loop evaluation benchmark: ObjectNav episodes/s (and simulator steps/s) of the
//! frontier (FBE) and random policies on a procedural house, the same episodes on one thread and
//! on all threads,
//! with the full agent loop of `ovexp-eval checkpoints` (sensor, mapping, planning, local
//! navigation). A checkpoint policy adds one goal-predictor inference per long-term goal; its
//! episodes/s is printed by `ovexp-eval checkpoints` itself.
//! Prints one JSON line per figure. Run: `cargo bench --bench eval [-- --quick]`.

use std::time::Instant;

use ovexp::eval::nav::{GoalClass, NavConfig, NavWorld, run_episode};
use ovexp::eval::policy::{GoalInput, GoalPolicy};
use ovexp::scene::{self, LoadOptions, SceneSource};
use ovexp::vocab::Vocabulary;
use rayon::prelude::*;

mod common;

fn main() {
    ovexp::io::tune_allocator();
    let quick = common::quick();
    let vocab = Vocabulary::embedded();
    let dir = tempfile::tempdir().expect("temporary folder");
    let house = ovexp::synth::generate(0, 1, vocab);
    let path = house.write(dir.path()).expect("write house");
    let src = SceneSource::from_glb(&path.join(format!("{}.semantic.glb", house.id))).unwrap();
    let sc = scene::load(&src, vocab, &LoadOptions::default()).unwrap();
    let cfg = NavConfig { max_steps: if quick { 150 } else { 500 }, ..NavConfig::default() };
    let mut world = NavWorld::new(&house.id, &sc, vocab.len(), &cfg);
    let goals: Vec<(GoalClass, String, String)> =
        vocab.split("objectnav6").unwrap().iter().filter_map(|n| Some((GoalClass::Category(vocab.category_index(n)?), n.clone(), "seen".to_string()))).collect();
    let threads = common::threads();
    let n = if quick { 2 } else { 4 } * threads.max(1);
    let episodes = world.episodes(&goals, n, 7, &cfg);
    for e in &episodes {
        world.distance_to_success(e.goal, &cfg);
    }
    let config = serde_json::json!({"house": house.id, "episodes": episodes.len(), "max_steps": cfg.max_steps, "map": cfg.map.size});
    for (name, policy) in [("fbe", GoalPolicy::Frontier), ("random", GoalPolicy::Random)] {
        let mut c = config.clone();
        c["policy"] = name.into();
        // The same episode set on one thread and on all threads (as `ovexp-eval checkpoints`
        // runs it: episodes in parallel).
        for t in [1, threads] {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(t).build().expect("thread pool");
            let (mut eps, mut steps) = (Vec::new(), Vec::new());
            for _ in 0..if quick { 1 } else { 3 } {
                let t0 = Instant::now();
                let n: usize = pool.install(|| episodes.par_iter().map(|e| run_episode(&world, e, &policy, &GoalInput::None, &cfg, 0, false).unwrap().steps).sum());
                let s = t0.elapsed().as_secs_f64();
                eps.push(episodes.len() as f64 / s);
                steps.push(n as f64 / s);
            }
            common::figure("eval.episodes_per_s", c.clone(), &eps, "episodes/s", t, "cpu");
            common::figure("eval.steps_per_s", c.clone(), &steps, "steps/s", t, "cpu");
        }
    }
}
