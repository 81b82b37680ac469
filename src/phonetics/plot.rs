//! A PNG plot of a trajectory: the six parameter curves over time, the phone boundaries as
//! faint vertical lines and the phone labels along the time axis (plotters, bitmap backend, with
//! the DejaVu Sans font embedded so that IPA labels render on any machine).

use std::path::{Path, PathBuf};
use std::sync::Once;

use plotters::prelude::*;
use plotters::style::FontStyle;

use crate::params::{Params, NAMES, N_PARAMS};

use super::trajectory::Label;

const FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// What can go wrong while plotting.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    #[error("cannot draw the plot {}: {message}", path.display())]
    Draw { path: PathBuf, message: String },
    #[error("nothing to plot: the trajectory has no rows")]
    Empty,
}

pub(crate) fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The font is part of the program; if it could not be parsed, text would be missing and
        // plotters reports that as a drawing error below.
        let _ = plotters::style::register_font("sans-serif", FontStyle::Normal, FONT);
    });
}

const COLOURS: [RGBColor; N_PARAMS] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
];

/// Draws `rows` (time, params) with the phone `labels` to a PNG of `size` pixels.
pub fn plot_trajectory(
    rows: &[(f64, Params)],
    labels: &[Label],
    title: &str,
    path: &Path,
    size: (u32, u32),
) -> Result<(), PlotError> {
    if rows.is_empty() {
        return Err(PlotError::Empty);
    }
    register_font();
    let err = |e: &dyn std::fmt::Display| PlotError::Draw {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let t_end = labels
        .last()
        .map_or(0.0, |l| l.end)
        .max(rows.last().map_or(0.0, |r| r.0))
        .max(1e-3);
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (_, p) in rows {
        for v in p {
            lo = lo.min(*v);
            hi = hi.max(*v);
        }
    }
    // Room below the curves for the labels.
    let span = (hi - lo).max(1.0);
    let y_lo = lo - 0.18 * span;
    let y_hi = hi + 0.05 * span;

    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(50)
        .build_cartesian_2d(0.0..t_end, y_lo..y_hi)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .x_desc("time (s)")
        .y_desc("parameter (0 = rest, 1 = one s.d.)")
        .label_style(("sans-serif", 14))
        .light_line_style(WHITE.mix(0.0))
        .draw()
        .map_err(|e| err(&e))?;

    // Phone boundaries and labels; labels are skipped where they would overlap.
    let px_per_s = f64::from(size.0.saturating_sub(80)) / t_end;
    let label_y = lo - 0.1 * span;
    let mut last_label_px = f64::NEG_INFINITY;
    for l in labels {
        chart
            .draw_series(std::iter::once(PathElement::new(
                vec![(l.start, y_lo), (l.start, y_hi)],
                BLACK.mix(0.12),
            )))
            .map_err(|e| err(&e))?;
        let centre = 0.5 * (l.start + l.end);
        let px = centre * px_per_s;
        if px - last_label_px < 14.0 {
            continue;
        }
        last_label_px = px;
        let text = if l.label.trim().is_empty() {
            "_"
        } else {
            l.label.as_str()
        };
        chart
            .draw_series(std::iter::once(Text::new(
                text.to_string(),
                (centre, label_y),
                ("sans-serif", 15).into_font().color(&BLACK).pos(
                    plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Center,
                    ),
                ),
            )))
            .map_err(|e| err(&e))?;
    }
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(0.0, 0.0), (t_end, 0.0)],
            BLACK.mix(0.3),
        )))
        .map_err(|e| err(&e))?;

    for (p, colour) in COLOURS.iter().enumerate() {
        chart
            .draw_series(LineSeries::new(
                rows.iter().map(|(t, v)| (*t, v[p])),
                colour.stroke_width(2),
            ))
            .map_err(|e| err(&e))?
            .label(NAMES[p])
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(3))
            });
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.85))
        .border_style(BLACK.mix(0.3))
        .label_font(("sans-serif", 14))
        .position(SeriesLabelPosition::UpperRight)
        .draw()
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))?;
    Ok(())
}
