//! A run's learning curves: `train_loss.csv` (the loss of every step) and `curves.png`, drawn by
//! `fit` after every epoch beside `metrics.jsonl`: training loss per step and per epoch,
//! validation loss, the targets' base-rate loss, and validation AP as a multiple of chance AP.

use std::path::Path;

use super::metrics::EpochMetrics;
use crate::{Error, Result};

/// File name of the per-step training losses in a run folder.
pub const STEP_LOSSES: &str = "train_loss.csv";
/// File name of the learning-curve plot in a run folder.
pub const CURVES: &str = "curves.png";

/// The `(step, loss)` pairs of `train_loss.csv` up to and including `upto` (a resumed run drops
/// the steps of the epoch it repeats). A missing file is an empty history; a malformed line is an
/// error naming it.
pub(super) fn read_step_losses(path: &Path, upto: usize) -> Result<Vec<(usize, f64)>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(Error::io(path, e)),
    };
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1).filter(|(_, l)| !l.trim().is_empty()) {
        let bad = || Error::Parse { path: path.to_path_buf(), line: i + 1, msg: format!("{line:?} is not `step,loss`; fix or remove the line") };
        let (s, l) = line.split_once(',').ok_or_else(bad)?;
        let (step, loss): (usize, f64) = (s.trim().parse().map_err(|_| bad())?, l.trim().parse().map_err(|_| bad())?);
        if step <= upto {
            out.push((step, loss));
        }
    }
    Ok(out)
}

/// Writes `train_loss.csv` atomically.
pub(super) fn write_step_losses(path: &Path, losses: &[(usize, f64)]) -> Result<()> {
    let mut s = String::from("step,loss\n");
    for (step, loss) in losses {
        s += &format!("{step},{loss:.6}\n");
    }
    crate::io::write_atomic(path, s.as_bytes())
}

/// Draws `curves.png`: left, the loss per step (grey), its mean per epoch (black), validation loss
/// (orange) and the base-rate loss of the training targets (dashed: what predicting the mean
/// target everywhere scores); right, validation AP ÷ chance AP (1 = nothing learnt).
pub(super) fn plot(path: &Path, steps: &[(usize, f64)], metrics: &[EpochMetrics]) -> Result<()> {
    use plotters::prelude::*;
    let max_step = steps.iter().map(|s| s.0).chain(metrics.iter().map(|m| m.step)).max().unwrap_or(1).max(1) as f64;
    // The y range leaves out the first steps' spikes: the 2nd-largest percentile of what is drawn.
    let mut ys: Vec<f64> = steps.iter().map(|s| s.1).chain(metrics.iter().filter_map(|m| m.val_loss)).filter(|v| v.is_finite()).collect();
    ys.sort_by(f64::total_cmp);
    let y_hi = ys.get(ys.len().saturating_sub(1 + ys.len() / 50)).copied().unwrap_or(1.0).max(1e-6) * 1.15;
    let y_lo = ys.first().copied().unwrap_or(0.0).min(y_hi) * 0.9;
    let ratios: Vec<(f64, f64)> = metrics.iter().filter_map(|m| Some((m.step as f64, m.val_ap? / m.val_chance_ap.filter(|&c| c > 0.0)?))).collect();
    let (orange, grey) = (RGBColor(230, 120, 20), RGBColor(170, 170, 170));
    crate::render::chart(path, 960, 400, |root| {
        let font = crate::render::plot_font();
        let (left, right) = root.split_horizontally(480);
        let mut chart =
            ChartBuilder::on(&left).caption("loss", (font, 18)).margin(10).x_label_area_size(36).y_label_area_size(56).build_cartesian_2d(0f64..max_step, y_lo..y_hi)?;
        chart
            .configure_mesh()
            .x_desc("step")
            .y_desc("BCE")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .light_line_style(WHITE)
            .label_style((font, 13))
            .axis_desc_style((font, 14))
            .draw()?;
        chart
            .draw_series(LineSeries::new(steps.iter().map(|&(s, l)| (s as f64, l)), grey.stroke_width(1)))?
            .label("train, per step")
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], grey.stroke_width(2)));
        // An epoch's last record holds its mean loss; the others are mid-epoch validations.
        let epoch_ends: Vec<&EpochMetrics> = metrics.iter().enumerate().filter(|(i, m)| metrics.get(i + 1).is_none_or(|n| n.epoch != m.epoch)).map(|(_, m)| m).collect();
        chart
            .draw_series(LineSeries::new(epoch_ends.iter().map(|m| (m.step as f64, m.train_loss)), BLACK.stroke_width(2)).point_size(3))?
            .label("train, epoch mean")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.stroke_width(2)));
        let val: Vec<(f64, f64)> = metrics.iter().filter_map(|m| Some((m.step as f64, m.val_loss?))).collect();
        if !val.is_empty() {
            chart
                .draw_series(LineSeries::new(val, orange.stroke_width(2)).point_size(3))?
                .label("validation")
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], orange.stroke_width(2)));
        }
        // The base rate of each epoch's targets, across that epoch's steps.
        let mut from = 0.0;
        for (i, m) in epoch_ends.iter().enumerate() {
            if let Some(b) = m.train_base_rate_loss {
                let drawn = chart.draw_series(DashedLineSeries::new([(from, b), (m.step as f64, b)], 8, 5, BLUE.mix(0.6).stroke_width(2)))?;
                if i == 0 {
                    drawn.label("base rate (mean target)").legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLUE.mix(0.6).stroke_width(2)));
                }
            }
            from = m.step as f64;
        }
        chart.configure_series_labels().position(SeriesLabelPosition::UpperRight).background_style(WHITE.mix(0.85)).border_style(BLACK.mix(0.3)).label_font((font, 13)).draw()?;

        let r_hi = ratios.iter().map(|r| r.1).fold(2.0f64, f64::max) * 1.1;
        let mut chart = ChartBuilder::on(&right)
            .caption("validation AP ÷ chance AP", (font, 18))
            .margin(10)
            .x_label_area_size(36)
            .y_label_area_size(44)
            .build_cartesian_2d(0f64..max_step, 0f64..r_hi)?;
        chart
            .configure_mesh()
            .x_desc("step")
            .y_desc("× chance")
            .x_label_formatter(&|x| format!("{x:.0}"))
            .y_label_formatter(&|y| format!("{y:.1}"))
            .light_line_style(WHITE)
            .label_style((font, 13))
            .axis_desc_style((font, 14))
            .draw()?;
        chart
            .draw_series(DashedLineSeries::new([(0.0, 1.0), (max_step, 1.0)], 8, 5, BLACK.mix(0.5).stroke_width(1)))?
            .label("chance")
            .legend(|(x, y)| PathElement::new([(x, y), (x + 20, y)], BLACK.mix(0.5).stroke_width(1)));
        if ratios.is_empty() {
            right.draw(&Text::new("no validation AP yet (no val split, or no targets in it)", (70, 190), (font, 14).into_font().color(&BLACK)))?;
        } else {
            chart
                .draw_series(LineSeries::new(ratios.iter().copied(), orange.stroke_width(2)).point_size(3))?
                .label("validation")
                .legend(move |(x, y)| PathElement::new([(x, y), (x + 20, y)], orange.stroke_width(2)));
        }
        chart.configure_series_labels().position(SeriesLabelPosition::UpperLeft).background_style(WHITE.mix(0.85)).border_style(BLACK.mix(0.3)).label_font((font, 13)).draw()?;
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_losses_round_trip_and_a_resume_drops_the_repeated_steps() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join(STEP_LOSSES);
        let losses: Vec<(usize, f64)> = (1..=10).map(|s| (s, 1.0 / s as f64)).collect();
        write_step_losses(&path, &losses).unwrap();
        let back = read_step_losses(&path, 6).unwrap();
        assert_eq!(back.len(), 6);
        assert!((back[5].1 - 1.0 / 6.0).abs() < 1e-6);
        std::fs::write(&path, "step,loss\n1,0.5\n2,zero\n").unwrap();
        let err = read_step_losses(&path, 10).unwrap_err().to_string();
        assert!(err.contains("train_loss.csv:3"), "{err}");
    }
}
