//! Evaluation outputs: the text table, `eval.csv`, the PNG plot of metrics against epoch and PNG
//! renders of episodes (map, trajectory, predicted probability heat map, goal).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::nav::{NavResult, NavSummary};
use super::offline::OfflineSummary;
use super::stats::Interval;
use crate::Result;
use crate::render::Canvas;

/// One row of the results: a method (checkpoint or baseline) on one goal split.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Row {
    pub method: String,
    pub epoch: Option<usize>,
    /// `seen` or `unseen`.
    pub split: String,
    pub nav: Option<NavSummary>,
    pub offline: Option<OfflineSummary>,
}

fn fmt(v: Option<f64>) -> String {
    v.map_or("–".into(), |v| format!("{v:.3}"))
}

fn fmt_ci(v: Option<Interval>) -> String {
    v.map_or("–".into(), |v| v.show())
}

fn fmt_diff(v: Option<Interval>) -> String {
    v.map_or("–".into(), |v| format!("{:+.3} [{:+.3}, {:+.3}]", v.mean, v.lo, v.hi))
}

/// The table printed by `ovexp-eval checkpoints`: every metric with its 95 % bootstrap interval;
/// `ΔSPL` and `Δhit` are the paired differences to FBE on the same episodes / cases, `×AP0`
/// the AP over the chance AP.
pub fn table(rows: &[Row]) -> String {
    let head = ["method", "split", "eps", "Success", "SPL", "ΔSPL vs fbe", "cases", "hit", "Δhit vs fbe", "AP", "AP0", "×AP0"];
    let mut lines = vec![head.map(String::from).to_vec()];
    for r in rows {
        let n = r.nav.as_ref();
        let o = r.offline.as_ref();
        lines.push(vec![
            r.method.clone(),
            r.split.clone(),
            n.map_or(0, |n| n.episodes).to_string(),
            fmt_ci(n.map(|n| n.success_ci)),
            fmt_ci(n.map(|n| n.spl_ci)),
            fmt_diff(n.and_then(|n| n.vs_fbe.as_ref()).map(|d| d.spl_diff)),
            o.map_or(0, |o| o.cases).to_string(),
            fmt_ci(o.map(|o| o.hit_rate_ci)),
            fmt_diff(o.and_then(|o| o.hit_rate_vs_fbe)),
            fmt_ci(o.and_then(|o| o.average_precision_ci)),
            fmt(o.and_then(|o| o.chance_ap)),
            o.and_then(|o| o.ap_over_chance).map_or("–".into(), |v| format!("{:.1} [{:.1}, {:.1}]", v.mean, v.lo, v.hi)),
        ]);
    }
    let widths: Vec<usize> = (0..head.len()).map(|c| lines.iter().map(|l| l[c].chars().count()).max().unwrap_or(0)).collect();
    let mut s = String::new();
    for l in &lines {
        let cells: Vec<String> = l.iter().zip(&widths).enumerate().map(|(i, (v, &w))| if i < 2 { format!("{v:<w$}") } else { format!("{v:>w$}") }).collect();
        s += cells.join("  ").trim_end();
        s.push('\n');
    }
    s += "intervals: 95 % bootstrap over episodes / cases; Δ: paired difference to fbe on the same episodes / cases\n";
    s
}

/// `eval.csv`: one line per row; `_lo`/`_hi` columns are the 95 % bootstrap interval.
pub fn csv(rows: &[Row]) -> String {
    let mut s = String::from(
        "method,epoch,split,episodes,success,success_lo,success_hi,spl,spl_lo,spl_hi,spl_vs_fbe,spl_vs_fbe_lo,spl_vs_fbe_hi,spl_ratio_fbe,spl_ratio_fbe_lo,spl_ratio_fbe_hi,distance_to_goal,distance_to_goal_lo,distance_to_goal_hi,\
         offline_cases,hit_rate,hit_rate_lo,hit_rate_hi,hit_vs_fbe,hit_vs_fbe_lo,hit_vs_fbe_hi,average_precision,average_precision_lo,average_precision_hi,chance_ap,ap_over_chance,ap_over_chance_lo,ap_over_chance_hi,bce\n",
    );
    let iv = |v: Option<Interval>| v.map_or(",,".to_string(), |v| format!("{:.6},{:.6},{:.6}", v.mean, v.lo, v.hi));
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.6}"));
    for r in rows {
        let n = r.nav.as_ref();
        let o = r.offline.as_ref();
        let d = n.and_then(|n| n.vs_fbe.as_ref());
        s += &format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            r.method,
            r.epoch.map_or(String::new(), |e| e.to_string()),
            r.split,
            n.map_or(0, |n| n.episodes),
            iv(n.map(|n| n.success_ci)),
            iv(n.map(|n| n.spl_ci)),
            iv(d.map(|d| d.spl_diff)),
            iv(d.map(|d| d.spl_ratio)),
            iv(n.map(|n| n.distance_to_goal_ci)),
            o.map_or(0, |o| o.cases),
            iv(o.map(|o| o.hit_rate_ci)),
            iv(o.and_then(|o| o.hit_rate_vs_fbe)),
            iv(o.and_then(|o| o.average_precision_ci)),
            opt(o.and_then(|o| o.chance_ap)),
            iv(o.and_then(|o| o.ap_over_chance)),
            opt(o.and_then(|o| o.bce)),
        );
    }
    s
}

/// Plots SPL and Success of the checkpoints against epoch (one panel per split), with the
/// baselines as horizontal lines.
pub fn plot(rows: &[Row], path: &Path) -> Result<()> {
    let splits = ["seen", "unseen"];
    let (pw, ph, pad) = (360i64, 220i64, 40i64);
    let mut cv = Canvas::new((2 * (pw + pad) + pad) as u32, (ph + 3 * pad + 40) as u32, [255, 255, 255]);
    let colors = [([200, 40, 40], "SPL"), ([40, 90, 200], "Success")];
    for (si, split) in splits.iter().enumerate() {
        let x0 = pad + si as i64 * (pw + pad);
        let y0 = pad;
        cv.text(x0, 8, &format!("{split} goals"), 2, [0, 0, 0]);
        cv.fill(x0, y0, pw, 1, [0, 0, 0]);
        cv.fill(x0, y0 + ph, pw, 1, [0, 0, 0]);
        cv.fill(x0, y0, 1, ph, [0, 0, 0]);
        cv.text(x0 - 30, y0 - 3, "1.0", 1, [0, 0, 0]);
        cv.text(x0 - 30, y0 + ph - 3, "0.0", 1, [0, 0, 0]);
        let pts: Vec<&Row> = rows.iter().filter(|r| r.split == *split && r.epoch.is_some() && r.nav.is_some()).collect();
        let max_epoch = pts.iter().filter_map(|r| r.epoch).max().unwrap_or(0).max(1) as i64;
        let y_of = |v: f64| y0 + ph - (v.clamp(0.0, 1.0) * ph as f64) as i64;
        for (ci, (color, _)) in colors.iter().enumerate() {
            let value = |r: &Row| r.nav.as_ref().map(|n| if ci == 0 { n.spl } else { n.success }).unwrap_or(0.0);
            // baselines: dashed lines, FBE long dashes, random short dashes, the prior dotted
            for (b, dash) in [("fbe", 12i64), ("random", 4), ("cooccurrence", 1)] {
                if let Some(r) = rows.iter().find(|r| r.split == *split && r.method == b) {
                    let y = y_of(value(r));
                    let mut x = x0;
                    while x < x0 + pw {
                        cv.fill(x, y, dash.min(x0 + pw - x), 1, color.map(|c| c / 2 + 100));
                        x += 2 * dash;
                    }
                }
            }
            let mut prev: Option<(i64, i64)> = None;
            for r in &pts {
                let x = x0 + r.epoch.unwrap_or(0) as i64 * (pw - 10) / max_epoch + 5;
                let y = y_of(value(r));
                cv.fill(x - 3, y - 3, 7, 7, *color);
                if let Some((px, py)) = prev {
                    let n = (x - px).abs().max((y - py).abs()).max(1);
                    for s in 0..=n {
                        cv.fill(px + (x - px) * s / n, py + (y - py) * s / n, 2, 2, *color);
                    }
                }
                prev = Some((x, y));
            }
        }
        cv.text(x0, y0 + ph + 8, &format!("epoch 0..{max_epoch}"), 1, [0, 0, 0]);
    }
    let mut x = pad;
    for (color, name) in colors {
        cv.fill(x, ph + 2 * pad + 10, 12, 12, color);
        x = cv.text(x + 16, ph + 2 * pad + 12, name, 1, [0, 0, 0]) + 20;
    }
    cv.text(x, ph + 2 * pad + 12, "dashed: fbe (long), random (short), cooccurrence (dotted)", 1, [0, 0, 0]);
    cv.save_png(path)
}

/// Renders an episode: the agent's final map (cropped to what it saw), the last predicted
/// probabilities as a red heat map over unexplored cells, the trajectory (blue), long-term goals
/// (orange) and the ground-truth goal cells (green outline), with a caption.
pub fn render_episode(r: &NavResult, goal_cells_world: &[(f32, f32)], path: &Path) -> Result<()> {
    let Some(map) = &r.map else { return Ok(()) };
    let m = map.frame.size;
    let (r0, r1, c0, c1) = crate::inspect::content_box(&[map]);
    let mut px = crate::inspect::map_pixels(map);
    if let Some(p) = &r.last_probabilities {
        let max = p.iter().cloned().fold(1e-6f32, f32::max);
        for i in 0..m * m {
            if map.explored[i] == 0 && p[i] > 0.0 {
                let a = (p[i] / max).clamp(0.0, 1.0);
                px[i] = [255, (255.0 * (1.0 - a)) as u8, (255.0 * (1.0 - a)) as u8];
            }
        }
    }
    for &(x, z) in goal_cells_world {
        if let Some(c) = map.frame.cell_of(x, z) {
            px[c as usize] = [30, 160, 60];
        }
    }
    let scale = (600 / (r1 - r0 + 1).max(c1 - c0 + 1)).clamp(1, 4) as i64;
    let (w, h) = ((c1 - c0 + 1) as i64 * scale, (r1 - r0 + 1) as i64 * scale);
    let mut cv = Canvas::new(w.max(320) as u32, (h + 30) as u32, [255, 255, 255]);
    for r in r0..=r1 {
        for c in c0..=c1 {
            cv.fill((c - c0) as i64 * scale, (r - r0) as i64 * scale, scale, scale, px[r * m + c]);
        }
    }
    let to_px = |x: f32, z: f32| map.frame.cell_of(x, z).map(|c| (((c as usize % m) as i64 - c0 as i64) * scale, ((c as usize / m) as i64 - r0 as i64) * scale));
    for p in &r.trajectory {
        if let Some((x, y)) = to_px(p.x, p.z) {
            cv.fill(x, y, scale.max(2), scale.max(2), [30, 60, 220]);
        }
    }
    for &g in &r.long_term_goals {
        let (x, z) = map.frame.center(g as u32);
        if let Some((x, y)) = to_px(x, z) {
            cv.fill(x - 3, y - 3, 7, 7, [240, 140, 0]);
        }
    }
    let caption = format!("{} {} goal {} ({}): {} spl {:.2} {} steps", r.scene, r.episode, r.goal, r.split, if r.success { "success" } else { "failure" }, r.spl, r.steps);
    cv.text(4, h + 8, &caption, 1, [0, 0, 0]);
    cv.save_png(path)
}
