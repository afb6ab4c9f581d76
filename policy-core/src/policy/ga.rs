//! GA: schedule the legal cluster with the highest age and fly towards it (paper §IV: age only).

use super::{best_cluster, step_toward, Policy};
use crate::shield::{Action, ActionMask, Move};
use crate::world::World;

/// The greedy-age baseline. Deterministic.
#[derive(Clone, Copy, Debug, Default)]
pub struct Greedy;

impl Policy for Greedy {
    fn name(&self) -> &'static str {
        "ga"
    }

    fn decide(&mut self, world: &World, u: usize, mask: &ActionMask) -> Action {
        let Some(me) = world.uav(u) else {
            return Action::IDLE;
        };
        let n = world.config().grid_n;
        let target = if mask.moves_sched != 0 {
            best_cluster(
                mask,
                |l| world.cluster_weight(l) * f32::from(world.cluster_age(l)),
                f32::NEG_INFINITY,
            )
        } else {
            None
        };
        match target {
            Some(l) => {
                let to = world.centroid_cell(usize::from(l));
                let mv = step_toward(me.cell, to, mask.moves_sched, n).unwrap_or(Move::Hover);
                Action {
                    mv,
                    schedule: Some(l),
                }
            }
            None => {
                let mv = step_toward(me.cell, me.cell, mask.moves_plain, n).unwrap_or(Move::Hover);
                Action { mv, schedule: None }
            }
        }
    }
}
