//! The trajectory plot of `firmware-sim replay --plot`: grid, BS, depots, devices coloured by
//! cluster, centroids as crosses, and each UAV's path, with axes in metres, a title and a
//! legend. The drawing is [`host_common::plot`]'s (the same map as the paper's Fig. 2 in
//! `host-trainer reproduce`); this module feeds it the replayed trajectories.

use std::path::Path;

use anyhow::Result;
use host_common::plot::{draw_trajectories, MapPanel, TrajectoryFigure, UavPath};
use policy_core::Deployment;

use crate::replay::Checked;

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

/// Draws the PNG (1400 x 1000 px: the map and the legend).
pub fn draw(path: &Path, dep: &Deployment, input: &PlotInput<'_>) -> Result<()> {
    let paths: Vec<UavPath> = input
        .checked
        .trajectories
        .iter()
        .map(|t| UavPath {
            start: t.start,
            moves: t.moves.clone(),
        })
        .collect();
    let uav_labels = paths
        .iter()
        .enumerate()
        .map(|(u, p)| {
            format!(
                "UAV {u} path (system {}), {} moves",
                u + 1,
                p.moves_before(input.max_slot)
            )
        })
        .collect();
    let fig = TrajectoryFigure {
        title: None,
        panels: vec![MapPanel {
            title: input.title.clone(),
            paths: &paths,
            max_slot: input.max_slot,
        }],
        uav_labels,
        notes: input.notes.clone(),
    };
    draw_trajectories(path, dep, &fig)
}
