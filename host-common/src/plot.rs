//! PNG figures: UAV trajectories over the scenario map (paper Fig. 2, and
//! `firmware-sim replay --plot`) and line/point charts in panels (Figs. 3 and 4, learning
//! curves). Bitmap backend of `plotters`; text through an embedded DejaVu Sans, so no system
//! fonts are needed.
//!
//! The trajectory map shows the grid, the base station, the charging depots, the devices
//! coloured by cluster (devices sharing a cell sit on a small ring around it), the centroids
//! as crosses with the cluster id, and each UAV's path, with axes in metres, titles and a
//! legend.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Once;

use anyhow::{anyhow, Result};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::{register_font, FontStyle};
use policy_core::grid::cell_offset_m;
use policy_core::grid::depot_cell;
use policy_core::Deployment;

/// The colour type of the figure styles (plotters').
pub use plotters::style::RGBColor;

/// Font family name the embedded DejaVu Sans is registered under.
pub const FONT: &str = "sans-serif";

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;

/// Registers the embedded DejaVu Sans (regular and bold) once per process.
pub fn register_fonts() -> Result<()> {
    static ONCE: Once = Once::new();
    static OK: AtomicBool = AtomicBool::new(false);
    ONCE.call_once(|| {
        let ok = register_font(FONT, FontStyle::Normal, dejavu::sans::regular()).is_ok()
            && register_font(FONT, FontStyle::Bold, dejavu::sans::bold()).is_ok();
        OK.store(ok, Ordering::SeqCst);
    });
    if OK.load(Ordering::SeqCst) {
        Ok(())
    } else {
        Err(anyhow!("cannot load the embedded DejaVu Sans font"))
    }
}

/// Colour of cluster `l`: hues spread by the golden ratio, alternating lightness, so
/// neighbouring ids differ.
pub fn cluster_colour(l: usize) -> HSLColor {
    let h = (l as f64 * 0.618_033_988_75).fract();
    let light = if l % 2 == 0 { 0.42 } else { 0.60 };
    HSLColor(h, 0.75, light)
}

/// Colour of UAV `u`'s path.
pub fn uav_colour(u: usize) -> RGBColor {
    PALETTE[u % PALETTE.len()]
}

/// A categorical palette (Tableau 10).
pub const PALETTE: [RGBColor; 10] = [
    RGBColor(214, 39, 40),
    RGBColor(31, 119, 180),
    RGBColor(44, 160, 44),
    RGBColor(148, 103, 189),
    RGBColor(255, 127, 14),
    RGBColor(23, 190, 207),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
];

fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing the plot failed: {e}")
}

/// One UAV's path: start cell and `(slot, cell after the move)` for each move.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct UavPath {
    /// Start cell (the UAV's depot; `None` when the scenario starts UAVs on random cells).
    pub start: Option<[u8; 2]>,
    /// `(slot, cell after the move)` for each move.
    pub moves: Vec<(u32, [u8; 2])>,
}

impl UavPath {
    /// Moves of slots `< max_slot` (all with `None`).
    pub fn moves_before(&self, max_slot: Option<u32>) -> usize {
        self.moves
            .iter()
            .filter(|(s, _)| max_slot.is_none_or(|m| *s < m))
            .count()
    }
}

/// One map panel: the scenario with one set of UAV paths.
#[derive(Clone, Debug)]
pub struct MapPanel<'a> {
    /// Title above the map.
    pub title: String,
    /// Paths per UAV.
    pub paths: &'a [UavPath],
    /// Draw only the moves of slots `< max_slot` (all with `None`).
    pub max_slot: Option<u32>,
}

/// A trajectory figure: one or more map panels side by side and one legend column.
#[derive(Clone, Debug)]
pub struct TrajectoryFigure<'a> {
    /// Figure title over all panels (`None`: only the panel titles).
    pub title: Option<String>,
    /// The maps.
    pub panels: Vec<MapPanel<'a>>,
    /// Legend text of each UAV's path, by UAV index.
    pub uav_labels: Vec<String>,
    /// Lines of text under the legend (statistics).
    pub notes: Vec<String>,
}

/// Draws a trajectory figure as a PNG. One panel: 1400 x 1000 px (map and legend); `n`
/// panels: `n` maps of 900 px and the legend, under the figure title.
pub fn draw_trajectories(path: &Path, dep: &Deployment, fig: &TrajectoryFigure<'_>) -> Result<()> {
    register_fonts()?;
    let n = fig.panels.len().max(1) as u32;
    let (map_w, legend_w, top) = if n == 1 && fig.title.is_none() {
        (1000u32, 400u32, 0u32)
    } else {
        (900, 430, if fig.title.is_some() { 60 } else { 0 })
    };
    let map_h = if n == 1 { 1000 } else { map_w + 30 };
    let root = BitMapBackend::new(path, (n * map_w + legend_w, map_h + top)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let body = if let Some(t) = &fig.title {
        root.titled(t, (FONT, 28).into_font().style(FontStyle::Bold))
            .map_err(err)?
    } else {
        root.clone()
    };
    let (maps, legend) = body.split_horizontally(n * map_w);
    let cells = maps.split_evenly((1, n as usize));
    for (area, panel) in cells.iter().zip(&fig.panels) {
        draw_map(area, dep, panel)?;
    }
    draw_legend(&legend, dep, fig)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Where each device is drawn (m) and its cluster: at its cell's centre, or, when devices
/// share the cell, on a small ring around it.
fn device_positions(dep: &Deployment) -> Vec<((f64, f64), usize)> {
    let cfg = &dep.config;
    let d = f64::from(cfg.cell_m);
    let mut per_cell: std::collections::HashMap<[u8; 2], (usize, usize)> = Default::default();
    for dev in &dep.devices {
        per_cell.entry(dev.cell).or_default().1 += 1;
    }
    let mut out = Vec::new();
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
        out.push((
            (f64::from(c[0]) + dx, f64::from(c[1]) + dy),
            usize::from(dev.cluster),
        ));
    }
    out
}

fn draw_map(area: &Area<'_>, dep: &Deployment, panel: &MapPanel<'_>) -> Result<()> {
    let cfg = &dep.config;
    let d = f64::from(cfg.cell_m);
    let half = f64::from(cfg.grid_n) * d / 2.0;
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 24).into_font().style(FontStyle::Bold))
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
    let mut dots = Vec::new();
    for (at, l) in device_positions(dep) {
        let colour = cluster_colour(l);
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
    let n_u = panel.paths.len();
    for (u, tr) in panel.paths.iter().enumerate() {
        let off = (u as f64 - (n_u as f64 - 1.0) / 2.0) * 0.07 * d;
        let at = |c: [u8; 2]| {
            let p = cell_offset_m(cfg, c);
            (f64::from(p[0]) + off, f64::from(p[1]) + off)
        };
        let mut pts: Vec<(f64, f64)> = tr.start.into_iter().map(at).collect();
        pts.extend(
            tr.moves
                .iter()
                .filter(|(s, _)| panel.max_slot.is_none_or(|m| *s < m))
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

fn draw_legend(area: &Area<'_>, dep: &Deployment, fig: &TrajectoryFigure<'_>) -> Result<()> {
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
    for (u, label) in fig.uav_labels.iter().enumerate() {
        let c = uav_colour(u);
        area.draw(&PathElement::new(
            vec![(x0, y), (x0 + 28, y)],
            c.mix(0.6).stroke_width(4),
        ))
        .map_err(err)?;
        area.draw(&row(y, label)).map_err(err)?;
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
    for note in &fig.notes {
        area.draw(&Text::new(note.clone(), (x0, y), (FONT, 16).into_font()))
            .map_err(err)?;
        y += 24;
    }
    Ok(())
}

/// Point marker of a chart series.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Marker {
    /// No marker.
    None,
    /// Filled circle.
    Circle,
    /// Filled triangle.
    Triangle,
    /// Filled square.
    Square,
    /// Cross.
    Cross,
    /// Hollow circle.
    Ring,
}

/// Line of a chart series.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Line {
    /// Points only.
    None,
    /// Solid line through the points in order.
    Solid,
    /// Dashed line.
    Dashed,
}

/// How a series is drawn.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeriesStyle {
    /// Colour.
    pub colour: RGBColor,
    /// Marker at each point.
    pub marker: Marker,
    /// Line through the points.
    pub line: Line,
    /// Line width (px).
    pub width: u32,
}

impl SeriesStyle {
    /// A solid line with markers.
    pub fn line(colour: RGBColor, marker: Marker) -> Self {
        Self {
            colour,
            marker,
            line: Line::Solid,
            width: 3,
        }
    }

    /// Markers only.
    pub fn points(colour: RGBColor, marker: Marker) -> Self {
        Self {
            colour,
            marker,
            line: Line::None,
            width: 2,
        }
    }
}

/// One series of a chart.
#[derive(Clone, Debug)]
pub struct Series {
    /// Legend text (empty: not in the legend).
    pub label: String,
    /// Style.
    pub style: SeriesStyle,
    /// `(x, y)` points, drawn in this order.
    pub points: Vec<(f64, f64)>,
    /// Optional text beside each point (same length as `points`, or empty).
    pub annotations: Vec<String>,
    /// Optional 95 % interval half-widths `(x, y)` of each point, drawn as error bars (same
    /// length as `points`, or empty; 0 or NaN draws no bar on that axis).
    pub errors: Vec<(f64, f64)>,
}

impl Series {
    /// A series without annotations.
    pub fn new(label: impl Into<String>, style: SeriesStyle, points: Vec<(f64, f64)>) -> Self {
        Self {
            label: label.into(),
            style,
            points,
            annotations: Vec::new(),
            errors: Vec::new(),
        }
    }

    /// The same series with error bars.
    pub fn with_errors(mut self, errors: Vec<(f64, f64)>) -> Self {
        self.errors = errors;
        self
    }
}

/// One chart panel.
#[derive(Clone, Debug)]
pub struct ChartPanel {
    /// Panel title.
    pub title: String,
    /// x axis description, with unit.
    pub x_desc: String,
    /// y axis description, with unit.
    pub y_desc: String,
    /// Series.
    pub series: Vec<Series>,
    /// Fixed x range (`None`: from the data).
    pub x_range: Option<(f64, f64)>,
    /// Fixed y range (`None`: from the data).
    pub y_range: Option<(f64, f64)>,
    /// Draw the legend inside this panel (upper right) instead of the shared strip.
    pub own_legend: bool,
}

/// A figure of chart panels in a grid, with a title and a shared legend strip at the bottom.
#[derive(Clone, Debug)]
pub struct ChartFigure {
    /// Figure title.
    pub title: String,
    /// Panels, row by row.
    pub panels: Vec<ChartPanel>,
    /// Panels per row.
    pub columns: usize,
    /// Size of one panel (px).
    pub panel_size: (u32, u32),
    /// Entries of the shared legend strip (empty: no strip).
    pub legend: Vec<(String, SeriesStyle)>,
    /// A line of small text under the legend (e.g. the settings).
    pub footnote: Option<String>,
}

fn data_range(vals: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for v in vals.filter(|v| v.is_finite()) {
        lo = lo.min(v);
        hi = hi.max(v);
    }
    if !lo.is_finite() {
        return (0.0, 1.0);
    }
    let span = hi - lo;
    let pad = if span > 0.0 {
        0.08 * span
    } else {
        0.1 * lo.abs().max(1e-3)
    };
    (lo - pad, hi + pad)
}

/// Decimals that resolve ticks over a range of width `span`.
fn decimals(span: f64) -> usize {
    if !(span.is_finite() && span > 0.0) {
        return 2;
    }
    let d = 1.0 - span.log10().floor();
    d.clamp(0.0, 6.0) as usize
}

fn draw_marker(
    chart_area: &DrawingArea<BitMapBackend<'_>, Shift>,
    at: (i32, i32),
    s: &SeriesStyle,
) -> Result<()> {
    let c = s.colour;
    match s.marker {
        Marker::None => {}
        Marker::Circle => chart_area
            .draw(&Circle::new(at, 6, c.filled()))
            .map_err(err)?,
        Marker::Ring => chart_area
            .draw(&Circle::new(at, 7, c.stroke_width(3)))
            .map_err(err)?,
        Marker::Triangle => chart_area
            .draw(&TriangleMarker::new(at, 8, c.filled()))
            .map_err(err)?,
        Marker::Square => chart_area
            .draw(&Rectangle::new(
                [(at.0 - 6, at.1 - 6), (at.0 + 6, at.1 + 6)],
                c.filled(),
            ))
            .map_err(err)?,
        Marker::Cross => chart_area
            .draw(&Cross::new(at, 7, c.stroke_width(3)))
            .map_err(err)?,
    }
    Ok(())
}

fn draw_legend_sample(
    area: &DrawingArea<BitMapBackend<'_>, Shift>,
    x: i32,
    y: i32,
    s: &SeriesStyle,
) -> Result<()> {
    match s.line {
        Line::None => {}
        Line::Solid => area
            .draw(&PathElement::new(
                vec![(x, y), (x + 36, y)],
                s.colour.stroke_width(s.width),
            ))
            .map_err(err)?,
        Line::Dashed => {
            for k in 0..3 {
                area.draw(&PathElement::new(
                    vec![(x + 14 * k, y), (x + 14 * k + 8, y)],
                    s.colour.stroke_width(s.width),
                ))
                .map_err(err)?;
            }
        }
    }
    draw_marker(area, (x + 18, y), s)
}

type Chart<'a, 'b> =
    ChartContext<'a, BitMapBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// A series marker at data point `pt`.
/// The 95 % error bars `(ex, ey)` of a point, with caps (an axis with 0 or NaN draws none);
/// `span` is the panel's `(x, y)` extent, which sizes the caps.
fn draw_error_bars(
    chart: &mut Chart<'_, '_>,
    (x, y): (f64, f64),
    (ex, ey): (f64, f64),
    (xs, ys): (f64, f64),
    colour: RGBColor,
) -> Result<()> {
    let bar = colour.stroke_width(2);
    let mut segments = Vec::new();
    if ey.is_finite() && ey > 0.0 {
        let cap = 0.006 * xs;
        segments.push([(x, y - ey), (x, y + ey)]);
        segments.push([(x - cap, y - ey), (x + cap, y - ey)]);
        segments.push([(x - cap, y + ey), (x + cap, y + ey)]);
    }
    if ex.is_finite() && ex > 0.0 {
        let cap = 0.008 * ys;
        segments.push([(x - ex, y), (x + ex, y)]);
        segments.push([(x - ex, y - cap), (x - ex, y + cap)]);
        segments.push([(x + ex, y - cap), (x + ex, y + cap)]);
    }
    for seg in segments {
        chart
            .draw_series(std::iter::once(PathElement::new(seg.to_vec(), bar)))
            .map_err(err)?;
    }
    Ok(())
}

fn draw_point(chart: &mut Chart<'_, '_>, pt: (f64, f64), s: &SeriesStyle) -> Result<()> {
    let c = s.colour;
    match s.marker {
        Marker::None => {}
        Marker::Circle => {
            chart
                .draw_series(std::iter::once(Circle::new(pt, 6, c.filled())))
                .map_err(err)?;
        }
        Marker::Ring => {
            chart
                .draw_series(std::iter::once(Circle::new(pt, 7, c.stroke_width(3))))
                .map_err(err)?;
        }
        Marker::Triangle => {
            chart
                .draw_series(std::iter::once(TriangleMarker::new(pt, 8, c.filled())))
                .map_err(err)?;
        }
        Marker::Square => {
            chart
                .draw_series(std::iter::once(
                    EmptyElement::at(pt) + Rectangle::new([(-6, -6), (6, 6)], c.filled()),
                ))
                .map_err(err)?;
        }
        Marker::Cross => {
            chart
                .draw_series(std::iter::once(Cross::new(pt, 7, c.stroke_width(3))))
                .map_err(err)?;
        }
    }
    Ok(())
}

/// The x (or y) values a series covers, error bars included.
fn extent(s: &Series, x: bool) -> Vec<f64> {
    let mut v = Vec::with_capacity(s.points.len() * 2);
    for (i, &(px, py)) in s.points.iter().enumerate() {
        let (c, e) = match s.errors.get(i) {
            Some(&(ex, ey)) => (if x { px } else { py }, if x { ex } else { ey }),
            None => (if x { px } else { py }, 0.0),
        };
        let e = if e.is_finite() { e } else { 0.0 };
        v.push(c - e);
        v.push(c + e);
    }
    v
}

fn draw_panel(area: &Area<'_>, p: &ChartPanel) -> Result<()> {
    let x_range = p.x_range.unwrap_or_else(|| {
        let r = data_range(p.series.iter().flat_map(|s| extent(s, true)));
        let has_notes = p.series.iter().any(|s| !s.annotations.is_empty());
        // Room on the right for the point annotations.
        if has_notes {
            (r.0, r.1 + 0.06 * (r.1 - r.0))
        } else {
            r
        }
    });
    let y_range = p
        .y_range
        .unwrap_or_else(|| data_range(p.series.iter().flat_map(|s| extent(s, false))));
    let (xd, yd) = (
        decimals(x_range.1 - x_range.0),
        decimals(y_range.1 - y_range.0),
    );
    let mut chart = ChartBuilder::on(area)
        .caption(&p.title, (FONT, 22).into_font().style(FontStyle::Bold))
        .margin(18)
        .x_label_area_size(55)
        .y_label_area_size(85)
        .build_cartesian_2d(x_range.0..x_range.1, y_range.0..y_range.1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .max_light_lines(1)
        .light_line_style(RGBColor(240, 240, 240))
        .bold_line_style(RGBColor(215, 215, 215))
        .x_labels(8)
        .y_labels(8)
        .x_label_formatter(&|v| format!("{v:.xd$}"))
        .y_label_formatter(&|v| format!("{v:.yd$}"))
        .x_desc(p.x_desc.as_str())
        .y_desc(p.y_desc.as_str())
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .draw()
        .map_err(err)?;
    for s in &p.series {
        let st = s.style;
        let line_style = st.colour.stroke_width(st.width);
        match st.line {
            Line::None => {}
            Line::Solid => {
                chart
                    .draw_series(std::iter::once(PathElement::new(
                        s.points.clone(),
                        line_style,
                    )))
                    .map_err(err)?;
            }
            Line::Dashed => {
                chart
                    .draw_series(DashedLineSeries::new(s.points.clone(), 10, 6, line_style))
                    .map_err(err)?;
            }
        }
        for (i, &pt) in s.points.iter().enumerate() {
            if let Some(&e) = s.errors.get(i) {
                let span = (x_range.1 - x_range.0, y_range.1 - y_range.0);
                draw_error_bars(&mut chart, pt, e, span, st.colour)?;
            }
            draw_point(&mut chart, pt, &st)?;
            if let Some(text) = s.annotations.get(i).filter(|t| !t.is_empty()) {
                chart
                    .draw_series(std::iter::once(
                        EmptyElement::at(pt)
                            + Text::new(
                                text.clone(),
                                (9, -22),
                                (FONT, 14).into_font().color(&st.colour),
                            ),
                    ))
                    .map_err(err)?;
            }
        }
    }
    if p.own_legend {
        let plot_area = chart.plotting_area().strip_coord_spec();
        let labelled: Vec<&Series> = p.series.iter().filter(|s| !s.label.is_empty()).collect();
        let (w, _) = plot_area.dim_in_pixel();
        let box_w = 250;
        let x0 = w as i32 - box_w - 8;
        let h = 26 * labelled.len() as i32 + 10;
        plot_area
            .draw(&Rectangle::new(
                [(x0, 8), (x0 + box_w, 8 + h)],
                WHITE.mix(0.85).filled(),
            ))
            .map_err(err)?;
        plot_area
            .draw(&Rectangle::new(
                [(x0, 8), (x0 + box_w, 8 + h)],
                RGBColor(160, 160, 160).stroke_width(1),
            ))
            .map_err(err)?;
        for (i, s) in labelled.iter().enumerate() {
            let y = 8 + 18 + 26 * i as i32;
            draw_legend_sample(&plot_area, x0 + 8, y, &s.style)?;
            plot_area
                .draw(&Text::new(
                    s.label.clone(),
                    (x0 + 54, y - 9),
                    (FONT, 15).into_font(),
                ))
                .map_err(err)?;
        }
    }
    Ok(())
}

/// Draws a chart figure as a PNG.
pub fn draw_charts(path: &Path, fig: &ChartFigure) -> Result<()> {
    register_fonts()?;
    let cols = fig.columns.max(1);
    let rows = fig.panels.len().div_ceil(cols).max(1);
    let (pw, ph) = fig.panel_size;
    let title_h = 60;
    let w = cols as u32 * pw;
    // Legend entries in columns as wide as the longest label.
    let longest = fig
        .legend
        .iter()
        .map(|l| l.0.chars().count())
        .max()
        .unwrap_or(0) as u32;
    let col_w = (longest * 10 + 90).max(160);
    let per_row = ((w - 40) / col_w).max(1) as usize;
    let legend_rows = fig.legend.len().div_ceil(per_row);
    let legend_h = if legend_rows == 0 {
        0
    } else {
        20 + 32 * legend_rows as u32
    };
    // Footnote wrapped at word boundaries (DejaVu Sans 15 px is under 8 px per character).
    let foot_lines = fig
        .footnote
        .as_deref()
        .map(|f| wrap(f, ((w.saturating_sub(40)) / 8).max(20) as usize))
        .unwrap_or_default();
    let foot_h = 22 * foot_lines.len() as u32 + if foot_lines.is_empty() { 0 } else { 8 };
    let h = title_h + rows as u32 * ph + legend_h + foot_h + 10;
    let root = BitMapBackend::new(path, (w, h)).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    root.draw(&Text::new(
        fig.title.clone(),
        (20, 16),
        (FONT, 26).into_font().style(FontStyle::Bold),
    ))
    .map_err(err)?;
    let (_, rest) = root.split_vertically(title_h);
    let (grid, bottom) = rest.split_vertically(rows as u32 * ph);
    let cells = grid.split_evenly((rows, cols));
    for (area, panel) in cells.iter().zip(&fig.panels) {
        draw_panel(area, panel)?;
    }
    for (i, (label, st)) in fig.legend.iter().enumerate() {
        let r = (i / per_row) as i32;
        let c = (i % per_row) as i32;
        let x = 30 + c * col_w as i32;
        let y = 20 + 32 * r;
        draw_legend_sample(&bottom, x, y, st)?;
        bottom
            .draw(&Text::new(
                label.clone(),
                (x + 48, y - 10),
                (FONT, 17).into_font(),
            ))
            .map_err(err)?;
    }
    for (i, line) in foot_lines.iter().enumerate() {
        bottom
            .draw(&Text::new(
                line.clone(),
                (20, legend_h as i32 + 4 + 22 * i as i32),
                (FONT, 15).into_font().color(&RGBColor(80, 80, 80)),
            ))
            .map_err(err)?;
    }
    root.present().map_err(err)?;
    Ok(())
}

/// Splits `text` into lines of at most `width` characters at spaces (a longer word stays whole).
fn wrap(text: &str, width: usize) -> Vec<String> {
    let mut lines = Vec::new();
    let mut line = String::new();
    for word in text.split(' ') {
        if !line.is_empty() && line.chars().count() + 1 + word.chars().count() > width {
            lines.push(std::mem::take(&mut line));
        }
        if !line.is_empty() {
            line.push(' ');
        }
        line.push_str(word);
    }
    if !line.is_empty() {
        lines.push(line);
    }
    lines
}

#[cfg(test)]
mod tests;
