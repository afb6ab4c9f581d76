//! The trajectory plot of `firmware-sim replay --plot`: grid, BS, depots, devices coloured by
//! cluster, centroids as crosses, and each UAV's path, with axes in metres, a title and a
//! legend. Bitmap backend; text through an embedded DejaVu Sans (no system fonts needed).

use std::path::Path;
use std::sync::Once;

use anyhow::{anyhow, Result};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use policy_core::physics::cell_offset_m;
use policy_core::world::depot_cell;
use policy_core::Deployment;

use crate::replay::Checked;

const FONT: &str = "sans-serif";

/// What to draw besides the scenario.
#[derive(Clone, Debug)]
pub struct PlotInput<'a> {
    /// Title line.
    pub title: String,
    /// Trajectories from [`crate::replay::check`], per UAV.
    pub checked: &'a Checked,
    /// Draw only the moves of slots `< max_slot` (all with `None`).
    pub max_slot: Option<u32>,
    /// Lines of text under the legend (statistics).
    pub notes: Vec<String>,
}

fn register_fonts() -> Result<()> {
    static ONCE: Once = Once::new();
    let mut ok = true;
    ONCE.call_once(|| {
        ok = register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
            && register_font(FONT, FontStyle::Bold, dejavu::sans::bold()).is_ok();
    });
    if ok {
        Ok(())
    } else {
        Err(anyhow!("cannot load the embedded DejaVu Sans font"))
    }
}

/// Colour of cluster `l` of `n`: hues spread by the golden ratio, alternating lightness, so
/// neighbouring ids differ.
fn cluster_colour(l: usize) -> HSLColor {
    let h = (l as f64 * 0.618_033_988_75).fract();
    let light = if l.is_multiple_of(2) { 0.42 } else { 0.60 };
    HSLColor(h, 0.75, light)
}

/// Colour of UAV `u`'s path.
fn uav_colour(u: usize) -> RGBColor {
    const C: [RGBColor; 8] = [
        RGBColor(214, 39, 40),
        RGBColor(31, 119, 180),
        RGBColor(44, 160, 44),
        RGBColor(148, 103, 189),
        RGBColor(255, 127, 14),
        RGBColor(23, 190, 207),
        RGBColor(140, 86, 75),
        RGBColor(227, 119, 194),
    ];
    C[u % C.len()]
}

fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing the plot failed: {e}")
}

/// Draws the PNG.
pub fn draw(path: &Path, dep: &Deployment, input: &PlotInput<'_>) -> Result<()> {
    register_fonts()?;
    let root = BitMapBackend::new(path, (1400, 1000)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let (left, right) = root.split_horizontally(1000);
    draw_map(&left, dep, input)?;
    draw_legend(&right, dep, input)?;
    root.present().map_err(err)?;
    Ok(())
}

fn draw_map(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    dep: &Deployment,
    input: &PlotInput<'_>,
) -> Result<()> {
    let cfg = &dep.config;
    let d = f64::from(cfg.cell_m);
    let half = f64::from(cfg.grid_n) * d / 2.0;
    let mut chart = ChartBuilder::on(area)
        .caption(&input.title, (FONT, 24).into_font().style(FontStyle::Bold))
        .margin(20)
        .x_label_area_size(55)
        .y_label_area_size(70)
        .build_cartesian_2d(-half..half, -half..half)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(usize::from(cfg.grid_n) + 1)
        .y_labels(usize::from(cfg.grid_n) + 1)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .x_desc("east = grid x (m from the BS)")
        .y_desc("north = grid y (m from the BS)")
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 18))
        .draw()
        .map_err(err)?;

    // Cell boundaries.
    let grid = RGBColor(200, 200, 200);
    let lines = (0..=cfg.grid_n).flat_map(|i| {
        let v = -half + f64::from(i) * d;
        [
            PathElement::new(vec![(v, -half), (v, half)], grid.stroke_width(1)),
            PathElement::new(vec![(-half, v), (half, v)], grid.stroke_width(1)),
        ]
    });
    chart.draw_series(lines).map_err(err)?;

    // Devices, coloured by cluster; devices sharing a cell sit on a small ring around it.
    let mut per_cell: std::collections::HashMap<[u8; 2], (usize, usize)> = Default::default();
    for dev in &dep.devices {
        per_cell.entry(dev.cell).or_default().1 += 1;
    }
    let mut dots = Vec::new();
    for dev in &dep.devices {
        let e = per_cell.entry(dev.cell).or_default();
        let (k, m) = (e.0, e.1);
        e.0 += 1;
        let c = cell_offset_m(cfg, dev.cell);
        let (dx, dy) = if m > 1 {
            let a = std::f64::consts::TAU * k as f64 / m as f64;
            (0.2 * d * a.cos(), 0.2 * d * a.sin())
        } else {
            (0.0, 0.0)
        };
        let colour = cluster_colour(usize::from(dev.cluster));
        let at = (f64::from(c[0]) + dx, f64::from(c[1]) + dy);
        dots.push(Circle::new(at, 5, colour.filled()));
        dots.push(Circle::new(at, 5, BLACK.mix(0.6).stroke_width(1)));
    }
    chart.draw_series(dots).map_err(err)?;

    // Centroids: crosses in the cluster colour, with the cluster id.
    for (l, c) in dep.centroids.iter().enumerate() {
        let colour = cluster_colour(l);
        let p = (f64::from(c[0]), f64::from(c[1]));
        chart
            .draw_series(std::iter::once(Cross::new(p, 9, colour.stroke_width(3))))
            .map_err(err)?;
        chart
            .draw_series(std::iter::once(Text::new(
                format!("{l}"),
                (p.0 + 0.08 * d, p.1 + 0.22 * d),
                (FONT, 13).into_font().color(&colour),
            )))
            .map_err(err)?;
    }

    // UAV paths, each slightly offset so that paths over the same cells stay visible.
    let n_u = input.checked.trajectories.len();
    for (u, tr) in input.checked.trajectories.iter().enumerate() {
        let off = (u as f64 - (n_u as f64 - 1.0) / 2.0) * 0.07 * d;
        let at = |c: [u8; 2]| {
            let p = cell_offset_m(cfg, c);
            (f64::from(p[0]) + off, f64::from(p[1]) + off)
        };
        let mut pts: Vec<(f64, f64)> = tr.start.into_iter().map(at).collect();
        pts.extend(
            tr.moves
                .iter()
                .filter(|(s, _)| input.max_slot.is_none_or(|m| *s < m))
                .map(|&(_, c)| at(c)),
        );
        let colour = uav_colour(u);
        // One element per segment: a polyline's joins would draw spikes at U-turns. Segments
        // flown often overlay and darken.
        let style = colour.mix(0.3).stroke_width(3);
        chart
            .draw_series(pts.windows(2).map(|w| PathElement::new(w.to_vec(), style)))
            .map_err(err)?;
        if let Some(&last) = pts.last() {
            chart
                .draw_series(std::iter::once(Circle::new(last, 8, colour.filled())))
                .map_err(err)?;
        }
    }

    // Depots and the BS on top.
    for dpt in 0..cfg.depots {
        let c = cell_offset_m(cfg, depot_cell(cfg.grid_n, dpt));
        let (x, y) = (f64::from(c[0]), f64::from(c[1]));
        let s = 0.28 * d;
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(x - s, y - s), (x + s, y + s)],
                BLACK.stroke_width(3),
            )))
            .map_err(err)?;
    }
    chart
        .draw_series(std::iter::once(TriangleMarker::new(
            (0.0, 0.0),
            12,
            BLACK.filled(),
        )))
        .map_err(err)?;
    Ok(())
}

fn draw_legend(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    dep: &Deployment,
    input: &PlotInput<'_>,
) -> Result<()> {
    let font = (FONT, 18).into_font();
    let x0 = 20;
    let mut y = 90;
    area.draw(&Text::new(
        "Legend",
        (x0, y - 40),
        (FONT, 22).into_font().style(FontStyle::Bold),
    ))
    .map_err(err)?;
    let row = |y: i32, text: &str| Text::new(text.to_string(), (x0 + 40, y - 10), font.clone());
    area.draw(&TriangleMarker::new((x0 + 12, y), 12, BLACK.filled()))
        .map_err(err)?;
    area.draw(&row(
        y,
        &format!("base station (h = {} m)", dep.config.physics.bs_height_m),
    ))
    .map_err(err)?;
    y += 36;
    area.draw(&Rectangle::new(
        [(x0, y - 12), (x0 + 24, y + 12)],
        BLACK.stroke_width(3),
    ))
    .map_err(err)?;
    area.draw(&row(y, "charging depot")).map_err(err)?;
    y += 36;
    let l_n = usize::from(dep.config.clusters);
    for k in 0..4 {
        area.draw(&Circle::new(
            (x0 + 3 + 6 * k, y),
            5,
            cluster_colour(k as usize).filled(),
        ))
        .map_err(err)?;
    }
    area.draw(&row(
        y,
        &format!("IoT device ({} in all)", dep.devices.len()),
    ))
    .map_err(err)?;
    y += 24;
    area.draw(&Text::new(
        "colour = cluster".to_string(),
        (x0 + 40, y - 10),
        (FONT, 15).into_font(),
    ))
    .map_err(err)?;
    y += 36;
    area.draw(&Cross::new(
        (x0 + 12, y),
        9,
        cluster_colour(1).stroke_width(3),
    ))
    .map_err(err)?;
    area.draw(&row(y, &format!("cluster centroid + id ({l_n} clusters)")))
        .map_err(err)?;
    y += 36;
    for (u, tr) in input.checked.trajectories.iter().enumerate() {
        let c = uav_colour(u);
        area.draw(&PathElement::new(
            vec![(x0, y), (x0 + 28, y)],
            c.mix(0.6).stroke_width(4),
        ))
        .map_err(err)?;
        area.draw(&row(
            y,
            &format!(
                "UAV {u} path (system {}), {} moves",
                u + 1,
                tr.moves
                    .iter()
                    .filter(|(s, _)| input.max_slot.is_none_or(|m| *s < m))
                    .count()
            ),
        ))
        .map_err(err)?;
        y += 32;
    }
    area.draw(&Text::new(
        "(darker where flown more often)".to_string(),
        (x0 + 40, y - 18),
        (FONT, 15).into_font(),
    ))
    .map_err(err)?;
    y += 26;
    area.draw(&Circle::new((x0 + 12, y), 8, BLACK.filled()))
        .map_err(err)?;
    area.draw(&row(y, "last cell (in the UAV's colour)"))
        .map_err(err)?;
    y += 50;
    for note in &input.notes {
        area.draw(&Text::new(note.clone(), (x0, y), (FONT, 16).into_font()))
            .map_err(err)?;
        y += 24;
    }
    Ok(())
}
