//! Planning on the agent's own map, shared by every agent in the toolkit: the planning grid
//! built from a categorical map ([`PlanGrid`]), path following with the discrete actions
//! ([`Navigator`]), and the frontier explorer ([`Explorer`]) that both the map factory's
//! goal-agnostic agent and the evaluation's agents (FBE, random, checkpoint policies) run on.

use crate::mapping::CategoricalMap;
use crate::sim::NavGrid;

/// Fraction of the scene's navigable floor (the navigation grid's cells) that `map` has
/// explored: `|explored ∩ floor| / |floor|` (0 for a scene without floor).
pub fn floor_coverage(map: &CategoricalMap, nav: &NavGrid) -> f32 {
    let (mut floor, mut seen) = (0usize, 0usize);
    for c in 0..nav.navigable.len() {
        if !nav.navigable[c] {
            continue;
        }
        floor += 1;
        let (x, z) = nav.center(c);
        seen += map.frame.cell_of(x, z).is_some_and(|m| map.explored[m as usize] > 0) as usize;
    }
    if floor == 0 { 0.0 } else { seen as f32 / floor as f32 }
}
