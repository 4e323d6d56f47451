//! Closed-loop ObjectNav in the simulator on a procedural house: the nearest-start episode is
//! reached and stopped at.

use ovexp::eval::nav::{NavConfig, NavWorld, run_episode};
use ovexp::eval::policy::GoalPolicy;
use ovexp::scene::{self, LoadOptions, SceneSource};
use ovexp::vocab::Vocabulary;

fn house(index: usize) -> (tempfile::TempDir, ovexp::scene::Scene) {
    let vocab = Vocabulary::embedded();
    let dir = tempfile::tempdir().unwrap();
    let h = ovexp::synth::generate(0, index, vocab);
    let path = h.write(dir.path()).unwrap();
    let src = SceneSource::from_glb(&path.join(format!("{}.semantic.glb", h.id))).unwrap();
    let sc = scene::load(&src, vocab, &LoadOptions::default()).unwrap();
    (dir, sc)
}

#[test]
fn frontier_agent_finds_a_nearby_goal_and_stops() {
    let vocab = Vocabulary::embedded();
    let (_d, sc) = house(0);
    let cfg = NavConfig::default();
    let mut w = NavWorld::new("h0", &sc, vocab.len(), &cfg);
    let chair = vocab.category_index("chair").unwrap();
    let eps = w.episodes(&[(chair, "chair".into(), "seen".into())], 6, 1, &cfg);
    assert!(!eps.is_empty());
    let mut near = eps.clone();
    near.sort_by(|a, b| a.shortest.total_cmp(&b.shortest));
    for e in &near {
        let r = run_episode(&w, e, &GoalPolicy::Frontier, &[], &cfg, 0, false);
        eprintln!("shortest {:.2} → success {} stop {} steps {} path {:.2} dtg {:.2}", e.shortest, r.success, r.called_stop, r.steps, r.path_length, r.distance_to_goal);
    }
    let e = &near[0];
    let r = run_episode(&w, e, &GoalPolicy::Frontier, &[], &cfg, 0, false);
    assert!(r.success, "{r:?}");
}
