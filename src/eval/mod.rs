//! Evaluation: long-term goal selection (paper Eq. 6 / PEANUT) and Habitat ObjectNav episode
//! files. (Offline metrics and closed-loop navigation build on these.)

pub mod episodes;

use crate::sim::geodesic_distance;

/// Long-term goal (paper Eq. 6, PEANUT `update_global_goal`): `argmax σ(P) · exp(−d / λ)` over
/// unexplored cells reachable from the agent, `d` the geodesic distance on the agent's own
/// passable grid. `prob` are probabilities (already sigmoid), `cell` the cell size and
/// `lambda` λ in metres (PEANUT: 5 m). Ties go to the lower cell index. `None` if no unexplored
/// cell is reachable.
pub fn select_long_term_goal(prob: &[f32], passable: &[bool], explored: &[bool], width: usize, depth: usize, agent: usize, cell: f32, lambda: f32) -> Option<usize> {
    let dist = geodesic_distance(passable, width, depth, &[agent]);
    let mut best: Option<(f32, usize)> = None;
    for c in 0..prob.len().min(dist.len()) {
        if explored[c] || !dist[c].is_finite() {
            continue;
        }
        let v = prob[c] * (-(dist[c] * cell) / lambda).exp();
        if best.map(|(b, _)| v > b).unwrap_or(true) {
            best = Some((v, c));
        }
    }
    best.map(|(_, c)| c)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flat_probability_prefers_the_nearest_cell_and_large_lambda_the_likeliest() {
        let (w, d) = (30, 1);
        let passable = vec![true; w * d];
        let mut explored = vec![false; w * d];
        explored[..5].iter_mut().for_each(|e| *e = true); // agent region explored
        let agent = 2;
        let flat = vec![0.5f32; w];
        assert_eq!(select_long_term_goal(&flat, &passable, &explored, w, d, agent, 0.05, 5.0), Some(5), "nearest unexplored cell");
        let mut peaked = vec![0.1f32; w];
        peaked[25] = 0.9;
        assert_eq!(select_long_term_goal(&peaked, &passable, &explored, w, d, agent, 0.05, 1e6), Some(25), "λ → ∞: most likely cell");
        assert_eq!(select_long_term_goal(&peaked, &passable, &explored, w, d, agent, 0.05, 0.05), Some(5), "λ small: nearest");
        // an unreachable high-probability cell is never chosen
        let mut walls = passable.clone();
        walls[20] = false;
        // reachable unexplored cells are 5..20, all at 0.1: the nearest wins
        assert_eq!(select_long_term_goal(&peaked, &walls, &explored, w, d, agent, 0.05, 1e6), Some(5));
        let all_explored = vec![true; w];
        assert_eq!(select_long_term_goal(&flat, &passable, &all_explored, w, d, agent, 0.05, 5.0), None);
    }
}
