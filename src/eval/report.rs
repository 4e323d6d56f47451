//! Evaluation outputs: the text tables (the compact one printed by default, [`table`] with every
//! column for `--wide`), `eval.csv`, the PNG plot of metrics against epoch and PNG renders of
//! episodes (map, trajectory, predicted probability heat map, goal).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::nav::{NavResult, NavSummary};
use super::offline::OfflineSummary;
use super::stats::Interval;
use crate::Result;
use crate::render::{Canvas, LABEL_PX, text_width};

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

/// Columns the compact table ([`compact_table`]) never exceeds.
pub const COMPACT_WIDTH: usize = 120;

/// Cells laid out in columns two spaces apart, the first `left` left-aligned, the others right.
fn layout(lines: &[Vec<String>], left: usize) -> String {
    let widths: Vec<usize> = (0..lines[0].len()).map(|c| lines.iter().map(|l| l[c].chars().count()).max().unwrap_or(0)).collect();
    let mut s = String::new();
    for l in lines {
        let cells: Vec<String> = l.iter().zip(&widths).enumerate().map(|(i, (v, &w))| if i < left { format!("{v:<w$}") } else { format!("{v:>w$}") }).collect();
        s += cells.join("  ").trim_end();
        s.push('\n');
    }
    s
}

/// `name` in at most `width` characters: its end behind `…` when longer (run names differ at
/// the front, epochs at the end).
fn shorten(name: &str, width: usize) -> String {
    let n = name.chars().count();
    if n <= width {
        return name.to_string();
    }
    let tail: String = name.chars().skip(n - width.saturating_sub(1)).collect();
    format!("…{tail}")
}

/// The table `ovexp-eval checkpoints` and `study` print: per method and goal split, the
/// closed-loop Success, SPL with its 95 % interval and SPL over FBE's (paired, with its
/// interval), and offline the hit rate with its interval and AP over chance; every line fits [`COMPACT_WIDTH`]
/// columns (long method names are shortened at the front). [`table`] has every column.
pub fn compact_table(rows: &[Row]) -> String {
    let head = ["method", "epoch", "split", "eps", "Success", "SPL [95 % CI]", "SPL/fbe [95 % CI]", "hit [95 % CI]", "×AP0"];
    let mut lines = vec![head.map(String::from).to_vec()];
    let mut zero_denominators = false;
    for r in rows {
        let n = r.nav.as_ref();
        let o = r.offline.as_ref();
        let ratio = n.and_then(|n| n.vs_fbe.as_ref()).map(|d| &d.spl_ratio);
        zero_denominators |= ratio.is_some_and(|q| q.interval.is_some() && q.zero_denominator_resamples > 0);
        lines.push(vec![
            r.method.clone(),
            r.epoch.map_or("–".into(), |e| e.to_string()),
            r.split.clone(),
            n.map_or(0, |n| n.episodes).to_string(),
            fmt(n.map(|n| n.success)),
            fmt_ci(n.map(|n| n.spl_ci)),
            ratio
                .and_then(|q| q.interval.map(|v| format!("{:.2} [{:.2}, {:.2}]{}", v.mean, v.lo, v.hi, if q.zero_denominator_resamples > 0 { "*" } else { "" })))
                .unwrap_or("–".into()),
            fmt_ci(o.map(|o| o.hit_rate_ci)),
            o.and_then(|o| o.ap_over_chance.as_ref()?.interval).map_or("–".into(), |v| format!("{:.1}", v.mean)),
        ]);
    }
    // the method column gives up what the others leave of the width
    let others: usize = (1..head.len()).map(|c| lines.iter().map(|l| l[c].chars().count()).max().unwrap_or(0) + 2).sum();
    let method_width = COMPACT_WIDTH.saturating_sub(others).max(8);
    for l in lines.iter_mut().skip(1) {
        l[0] = shorten(&l[0], method_width);
    }
    let mut s = layout(&lines, 3);
    s += "Success, SPL: mean [95 % cluster bootstrap over scenes, episodes]; SPL/fbe: paired with fbe on the same episodes\n";
    s += "hit: offline hit rate; ×AP0: offline AP over chance; –: undefined; every column: --wide, eval.csv, eval.json\n";
    if zero_denominators {
        s += "*: some resamples had fbe's SPL 0 and were left out of the interval (eval.json counts them)\n";
    }
    s
}

/// The full table (`ovexp-eval checkpoints --wide`): every metric with its 95 % bootstrap interval;
/// `ΔSPL` and `Δhit` are the paired differences to FBE on the same episodes / cases, `×AP0`
/// the AP over the chance AP.
pub fn table(rows: &[Row]) -> String {
    let head = ["method", "split", "eps", "Success", "SPL", "ΔSPL vs fbe", "SPL/fbe", "cases", "hit", "Δhit vs fbe", "hit, not in view", "AP", "AP0", "×AP0"];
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
            n.and_then(|n| n.vs_fbe.as_ref()).map_or("–".into(), |d| d.spl_ratio.show(2)),
            o.map_or(0, |o| o.cases).to_string(),
            fmt_ci(o.map(|o| o.hit_rate_ci)),
            fmt_diff(o.and_then(|o| o.hit_rate_vs_fbe)),
            o.and_then(|o| o.hit_rate_not_in_view.map(|h| format!("{} ({})", h.show(), o.cases_not_in_view))).unwrap_or("–".into()),
            fmt_ci(o.and_then(|o| o.average_precision_ci)),
            fmt(o.and_then(|o| o.chance_ap)),
            o.and_then(|o| o.ap_over_chance.as_ref()).map_or("–".into(), |v| v.show(1)),
        ]);
    }
    let mut s = layout(&lines, 2);
    s += "intervals: 95 % cluster bootstrap (scenes, then episodes within them, then offline cases within those); Δ: paired difference to fbe on the same episodes / cases; –: undefined (eval.json says why)\n";
    s += "hit, not in view: over the cases (how many) whose goal is not on the input map yet, the only ones where the long-term goal matters in closed loop\n";
    s
}

/// `eval.csv`: one line per row; `_lo`/`_hi` columns are the 95 % bootstrap interval; an
/// undefined ratio has empty fields (`eval.json` gives the reason).
pub fn csv(rows: &[Row]) -> String {
    let mut s = String::from(
        "method,epoch,split,episodes,success,success_lo,success_hi,spl,spl_lo,spl_hi,spl_vs_fbe,spl_vs_fbe_lo,spl_vs_fbe_hi,spl_ratio_fbe,spl_ratio_fbe_lo,spl_ratio_fbe_hi,distance_to_goal,distance_to_goal_lo,distance_to_goal_hi,\
         offline_cases,hit_rate,hit_rate_lo,hit_rate_hi,hit_vs_fbe,hit_vs_fbe_lo,hit_vs_fbe_hi,average_precision,average_precision_lo,average_precision_hi,chance_ap,ap_over_chance,ap_over_chance_lo,ap_over_chance_hi,bce,\
         offline_cases_not_in_view,hit_rate_not_in_view,hit_rate_not_in_view_lo,hit_rate_not_in_view_hi\n",
    );
    let iv = |v: Option<Interval>| v.map_or(",,".to_string(), |v| format!("{:.6},{:.6},{:.6}", v.mean, v.lo, v.hi));
    let opt = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v:.6}"));
    for r in rows {
        let n = r.nav.as_ref();
        let o = r.offline.as_ref();
        let d = n.and_then(|n| n.vs_fbe.as_ref());
        s += &format!(
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
            r.method,
            r.epoch.map_or(String::new(), |e| e.to_string()),
            r.split,
            n.map_or(0, |n| n.episodes),
            iv(n.map(|n| n.success_ci)),
            iv(n.map(|n| n.spl_ci)),
            iv(d.map(|d| d.spl_diff)),
            iv(d.and_then(|d| d.spl_ratio.interval)),
            iv(n.map(|n| n.distance_to_goal_ci)),
            o.map_or(0, |o| o.cases),
            iv(o.map(|o| o.hit_rate_ci)),
            iv(o.and_then(|o| o.hit_rate_vs_fbe)),
            iv(o.and_then(|o| o.average_precision_ci)),
            opt(o.and_then(|o| o.chance_ap)),
            iv(o.and_then(|o| o.ap_over_chance.as_ref().and_then(|r| r.interval))),
            opt(o.and_then(|o| o.bce)),
            o.map_or(0, |o| o.cases_not_in_view),
            iv(o.and_then(|o| o.hit_rate_not_in_view)),
        );
    }
    s
}

/// Plots SPL and Success of the checkpoints against epoch (one panel per split) with their 95 %
/// intervals as error bars, and the baselines as horizontal lines (FBE with its interval as a
/// band). The legend sits below the panels, outside the data.
pub fn plot(rows: &[Row], path: &Path) -> Result<()> {
    use plotters::prelude::*;
    const METRICS: [(&str, RGBColor); 2] = [("SPL", RGBColor(200, 40, 40)), ("Success", RGBColor(40, 90, 200))];
    const BASELINES: [&str; 3] = ["fbe", "random", "cooccurrence"];
    let metric = |n: &NavSummary, m: usize| if m == 0 { n.spl_ci } else { n.success_ci };
    crate::render::chart(path, 960, 440, |root| {
        let font = crate::render::plot_font();
        let (panels, legend) = root.split_vertically(370);
        let max_epoch = rows.iter().filter(|r| r.nav.is_some()).filter_map(|r| r.epoch).max().unwrap_or(0).max(1);
        for (area, split) in panels.split_evenly((1, 2)).iter().zip(["seen", "unseen"]) {
            let mut chart = ChartBuilder::on(area)
                .caption(format!("{split} goals"), (font, 18))
                .margin(10)
                .x_label_area_size(36)
                .y_label_area_size(44)
                .build_cartesian_2d(-0.3f64..max_epoch as f64 + 0.3, 0f64..1f64)?;
            chart
                .configure_mesh()
                .x_desc("epoch")
                .y_desc("SPL / Success")
                .x_labels(max_epoch.min(10) + 1)
                .x_label_formatter(&|x| format!("{x:.0}"))
                .light_line_style(WHITE)
                .label_style((font, 13))
                .axis_desc_style((font, 14))
                .draw()?;
            for (m, (_, color)) in METRICS.iter().enumerate() {
                for (b, name) in BASELINES.iter().enumerate() {
                    let Some(ci) = rows.iter().find(|r| r.split == split && r.method == *name).and_then(|r| r.nav.as_ref()).map(|n| metric(n, m)) else { continue };
                    let ends = [(-0.3, ci.mean), (max_epoch as f64 + 0.3, ci.mean)];
                    let style = color.mix(0.8).stroke_width(2);
                    match b {
                        0 => {
                            chart.draw_series([Rectangle::new([(-0.3, ci.lo), (max_epoch as f64 + 0.3, ci.hi)], color.mix(0.12).filled())])?;
                            chart.draw_series(DashedLineSeries::new(ends, 12, 6, style))?;
                        }
                        1 => {
                            chart.draw_series(DashedLineSeries::new(ends, 3, 5, style))?;
                        }
                        _ => {
                            chart.draw_series(DashedLineSeries::new(ends, 10, 4, color.mix(0.5).stroke_width(2)))?;
                        }
                    }
                }
                let mut points: Vec<(usize, super::stats::Interval)> =
                    rows.iter().filter(|r| r.split == split).filter_map(|r| Some((r.epoch?, metric(r.nav.as_ref()?, m)))).collect();
                points.sort_by_key(|p| p.0);
                chart.draw_series(LineSeries::new(points.iter().map(|(e, ci)| (*e as f64, ci.mean)), color.stroke_width(2)))?;
                chart.draw_series(points.iter().map(|(e, ci)| PathElement::new([(*e as f64, ci.lo), (*e as f64, ci.hi)], color.stroke_width(1))))?;
                chart.draw_series(points.iter().map(|(e, ci)| Circle::new((*e as f64, ci.mean), 4, color.filled())))?;
            }
        }
        // The legend: metric colours, then what each line style is.
        let text = |s: &str, x: i32, y: i32| Text::new(s.to_string(), (x, y), (font, 14).into_font().color(&BLACK));
        let mut x = 50;
        for (name, color) in METRICS {
            legend.draw(&Rectangle::new([(x, 12), (x + 14, 26)], color.filled()))?;
            legend.draw(&text(name, x + 20, 11))?;
            x += 30 + crate::render::text_width(name, 14.0) as i32;
        }
        let styles = [("checkpoint per epoch (bars: 95 % CI)", 0), ("fbe (band: 95 % CI)", 1), ("random", 2), ("co-occurrence prior", 3)];
        let (mut x, y) = (50, 48);
        for (name, kind) in styles {
            let seg = [(x, y + 7), (x + 34, y + 7)];
            let grey = RGBColor(60, 60, 60);
            match kind {
                0 => {
                    legend.draw(&PathElement::new(seg, grey.stroke_width(2)))?;
                    legend.draw(&Circle::new((x + 17, y + 7), 4, grey.filled()))?;
                }
                1 => legend
                    .draw(&PathElement::new([(x, y + 7), (x + 12, y + 7)], grey.stroke_width(2)))
                    .and_then(|()| legend.draw(&PathElement::new([(x + 18, y + 7), (x + 30, y + 7)], grey.stroke_width(2))))?,
                2 => {
                    for k in 0..5 {
                        legend.draw(&PathElement::new([(x + 8 * k, y + 7), (x + 8 * k + 3, y + 7)], grey.stroke_width(2)))?;
                    }
                }
                _ => legend
                    .draw(&PathElement::new([(x, y + 7), (x + 10, y + 7)], grey.mix(0.5).stroke_width(2)))
                    .and_then(|()| legend.draw(&PathElement::new([(x + 14, y + 7), (x + 24, y + 7)], grey.mix(0.5).stroke_width(2))))?,
            }
            legend.draw(&text(name, x + 42, y))?;
            x += 60 + crate::render::text_width(name, 14.0) as i32;
        }
        Ok(())
    })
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
    let caption = format!("{} {} goal {} ({}): {}, SPL {:.2}, {} steps", r.scene, r.episode, r.goal, r.split, if r.success { "success" } else { "failure" }, r.spl, r.steps);
    let key = [("trajectory", [30, 60, 220]), ("long-term goals", [240, 140, 0]), ("goal cells", [30, 160, 60]), ("predicted probability", [255, 60, 60])];
    let key_w: i64 = key.iter().map(|(name, _)| 20 + text_width(name, LABEL_PX) + 12).sum();
    let mut cv = Canvas::new(w.max(text_width(&caption, LABEL_PX) + 8).max(key_w + 8) as u32, (h + 48) as u32, [255, 255, 255]);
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
    cv.text(4, h + 6, &caption, LABEL_PX, [0, 0, 0]);
    let mut x = 4;
    for (name, color) in key {
        cv.fill(x, h + 28, 12, 12, color);
        x += 16 + cv.text(x + 16, h + 26, name, LABEL_PX, [0, 0, 0]) + 12;
    }
    cv.save_png(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn nav(spl: f64, success: f64) -> NavSummary {
        let ci = |m: f64| Interval { mean: m, lo: m - 0.05, hi: m + 0.05 };
        NavSummary { episodes: 100, success, spl, distance_to_goal: 1.0, success_ci: ci(success), spl_ci: ci(spl), distance_to_goal_ci: ci(1.0), vs_fbe: None }
    }

    fn row(method: &str, epoch: Option<usize>, split: &str, spl: f64, success: f64) -> Row {
        Row { method: method.into(), epoch, split: split.into(), nav: Some(nav(spl, success)), offline: None }
    }

    #[test]
    fn the_metric_plot_draws_both_panels_and_a_legend_below_them() {
        let mut rows = Vec::new();
        for split in ["seen", "unseen"] {
            rows.push(row("fbe", None, split, 0.4, 0.8));
            rows.push(row("random", None, split, 0.2, 0.5));
            rows.push(row("cooccurrence", None, split, 0.3, 0.6));
            for e in 0..3 {
                rows.push(row(&format!("epoch-{e:03}"), Some(e), split, 0.35 + 0.03 * e as f64, 0.7 + 0.05 * e as f64));
            }
        }
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("eval.png");
        plot(&rows, &path).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), (960, 440));
        let red = |x0: u32, x1: u32, y0: u32, y1: u32| (x0..x1).flat_map(|x| (y0..y1).map(move |y| (x, y))).filter(|&(x, y)| img.get_pixel(x, y).0 == [200, 40, 40]).count();
        assert!(red(0, 480, 0, 370) > 50, "the seen panel has SPL lines");
        assert!(red(480, 960, 0, 370) > 50, "the unseen panel has SPL lines");
        assert!(red(0, 960, 370, 440) > 50, "the legend's SPL swatch is below the panels");
        let dark = (0..960).flat_map(|x| (370..440).map(move |y| (x, y))).filter(|&(x, y)| img.get_pixel(x, y).0.iter().all(|&c| c < 80)).count();
        assert!(dark > 200, "the legend has text ({dark} dark pixels)");
    }

    /// Rows with every kind of cell: paired and unpaired, undefined and zero-denominator ratios,
    /// offline scores with and without AP, a not-in-view subset, a checkpoint epoch.
    fn full_rows(method_name_len: usize) -> Vec<Row> {
        use super::super::nav::PairedNav;
        use crate::metrics::stats::Ratio;
        let ci = |m: f64| Interval { mean: m, lo: m - 0.05, hi: m + 0.04 };
        let ratio =
            |m: Option<f64>, zero: usize| Ratio { interval: m.map(ci), undefined: m.is_none().then(|| "fbe SPL 0".into()), zero_denominator_resamples: zero, resamples: 2000 };
        let offline = |ap: Option<f64>, niv: usize| OfflineSummary {
            cases: 500,
            bce: ap.map(|_| 0.2),
            average_precision: ap,
            chance_ap: ap.map(|a| a / 3.0),
            hit_rate: 0.31,
            hit_rate_ci: ci(0.31),
            average_precision_ci: ap.map(ci),
            chance_ap_ci: ap.map(|a| ci(a / 3.0)),
            ap_over_chance: ap.map(|_| ratio(Some(3.0), 0)),
            bce_ci: None,
            hit_rate_vs_fbe: ap.map(|_| ci(0.02)),
            cases_not_in_view: niv,
            hit_rate_not_in_view: (niv > 0).then(|| ci(0.2)),
        };
        let mut rows = Vec::new();
        for split in ["seen", "unseen"] {
            rows.push(Row { method: "fbe".into(), epoch: None, split: split.into(), nav: Some(nav(0.412, 0.8)), offline: Some(offline(None, 120)) });
            for (i, (name, r)) in [("random", ratio(Some(0.5), 0)), ("room_oracle_entered", ratio(None, 0)), ("cooccurrence", ratio(Some(1.25), 17))].into_iter().enumerate() {
                let mut n = nav(0.3 + 0.01 * i as f64, 0.6);
                n.vs_fbe = Some(PairedNav { episodes: 100, success_diff: ci(-0.1), spl_diff: ci(-0.05), spl_ratio: r });
                rows.push(Row { method: name.into(), epoch: None, split: split.into(), nav: Some(n), offline: Some(offline(Some(0.12), if split == "seen" { 0 } else { 500 })) });
            }
            let long = format!("{}/epoch-012", "r".repeat(method_name_len));
            let mut n = nav(0.456, 0.9);
            n.vs_fbe = Some(PairedNav { episodes: 100, success_diff: ci(0.1), spl_diff: ci(0.04), spl_ratio: ratio(Some(112.25), 0) });
            rows.push(Row { method: long, epoch: Some(12), split: split.into(), nav: Some(n), offline: Some(offline(Some(0.34), 7)) });
            rows.push(Row { method: "ground_truth".into(), epoch: None, split: split.into(), nav: None, offline: None });
        }
        rows
    }

    #[test]
    fn the_wide_table_is_the_table_printed_before() {
        // tests/fixtures/wide-table.txt is what the table printed before the compact table
        // (commit a15d103) for these rows; `--wide` must print exactly that
        // (OVEXP_BLESS=1 rewrites it: only for a deliberate change of the wide table)
        let got = format!("{}\n{}\n{}", table(&full_rows(3)), table(&full_rows(40)), table(&[]));
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/wide-table.txt");
        if std::env::var_os("OVEXP_BLESS").is_some() {
            std::fs::write(path, &got).unwrap();
        }
        assert_eq!(got, std::fs::read_to_string(path).unwrap());
    }

    #[test]
    fn the_compact_table_fits_120_columns_and_keeps_every_row() {
        for len in [3, 30, 200] {
            let rows = full_rows(len);
            let t = compact_table(&rows);
            for line in t.lines() {
                assert!(line.chars().count() <= COMPACT_WIDTH, "{} columns:\n{line}", line.chars().count());
            }
            assert_eq!(t.lines().filter(|l| l.contains("unseen")).count(), rows.len() / 2, "{t}");
            assert!(t.lines().next().unwrap().starts_with("method"), "{t}");
            assert!(t.contains("0.412 [0.362, 0.462]") && t.contains("112.25 [112.20, 112.29]") && t.contains("1.25 [1.20, 1.29]*"), "{t}");
            assert!(t.contains("epoch-012") && t.contains("oracle_entered") && t.contains("0.310 [0.260, 0.350]"), "{t}");
            assert!(t.contains("*: some resamples"), "{t}");
        }
        // with ratios of everyday size every method name fits whole
        let everyday: Vec<Row> = full_rows(3).into_iter().filter(|r| r.epoch.is_none()).collect();
        assert!(compact_table(&everyday).contains("room_oracle_entered  "), "{}", compact_table(&everyday));
        let short = compact_table(&full_rows(3));
        assert!(short.contains("rrr/epoch-012"), "a name that fits is kept whole:\n{short}");
        assert!(compact_table(&full_rows(200)).contains("…rrr"), "a long name loses its front");
    }
}
