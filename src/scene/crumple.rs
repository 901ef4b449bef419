//! A cloth crumpled by its scene's pushes in turn: the first on the flat cloth, each later one
//! pressing its material where the earlier ones left it, every push settling before the next.
//! `generate` and `smooth` both start from here, so a crumpled test cloth re-simulates exactly.

use super::Scene;
use crate::cloth::PARTICLES;
use crate::config::Config;
use crate::episode::{Batch, Episode, Stage};
use crate::infra::progress::ChunkProgress;
use crate::render::Look;
use crate::sim::health::{assess, Health, HealthLimits};
use crate::sim::layout::InstanceParams;
use crate::sim::scenario::Push;
use crate::Result;
use rayon::prelude::*;

/// Cloths after their last push.
pub struct Crumpled {
    /// The cloths once the last push has settled, rendered with their looks when asked.
    pub episode: Episode,
    /// Per cloth, every push as it was executed (the first as drawn; later ones placed where
    /// their material lay), in order.
    pub placed: Vec<Vec<Push>>,
    /// Per cloth, its health over every push ([`Health::after`]).
    pub health: Vec<Health>,
}

/// Crumples the cloths of `scenes` (sample ids `ids`) by every push of each, all cloths together
/// push by push; only the last state is rendered (when `render`). `progress(share of the work
/// behind, 0..=1, what is running)` hears as it goes.
pub fn crumple(
    stage: &Stage,
    cfg: &Config,
    scenes: &[Scene],
    ids: &[u64],
    render: bool,
    limits: &HealthLimits,
    progress: &mut dyn FnMut(f64, String),
) -> Result<Crumpled> {
    let sim = &cfg.sim;
    // Pushes after the first press on folds: finer substeps (`SimConfig::later_push_dt`).
    let later = sim.for_later_pushes();
    let n = scenes.len();
    let pushes = 1 + scenes.first().map_or(0, |s| s.later.len());
    if scenes.iter().any(|s| s.later.len() + 1 != pushes) {
        return Err(crate::Error::InvalidArgument("the cloths of one batch must have as many pushes each".into()));
    }
    let looks: Vec<&Look> = scenes.iter().map(|s| &s.look).collect();
    let mut placed: Vec<Vec<Push>> = scenes.iter().map(|s| vec![s.push.clone()]).collect();
    let mut params: Vec<InstanceParams> = scenes.iter().map(|s| s.params(sim)).collect();
    let mut health: Vec<Health> = Vec::with_capacity(n);
    let mut state: Option<Episode> = None;
    for j in 0..pushes {
        let last = j + 1 == pushes;
        let mut report = |at: usize, p: ChunkProgress| {
            let share = (j as f64 + (at as f64 + p.fraction() * p.instances as f64) / n.max(1) as f64) / pushes as f64;
            let what = if pushes > 1 { format!("push {}/{pushes}: {}", j + 1, p.detail()) } else { p.detail() };
            progress(share, what)
        };
        let start = state.as_ref().map(|e| e.positions.as_slice());
        let batch = Batch { params: &params, start, ids, looks: Some(&looks) };
        let mut episode = stage.run(if j == 0 { sim } else { &later }, batch, None, render && last, &mut report)?;
        if let Some(earlier) = &state {
            // Wall time and substeps count every push.
            episode.simulate_s += earlier.simulate_s;
            episode.render_s += earlier.render_s;
            episode.substeps += earlier.substeps;
        }
        // Each cloth's layer test is independent and costs ~4 ms: on every core.
        health = (0..n)
            .into_par_iter()
            .map(|k| {
                let now = assess(sim, &scenes[k].material, limits, &episode.states[k], episode.cloth(k));
                match health.get(k) {
                    Some(earlier) => now.after(earlier),
                    None => now,
                }
            })
            .collect();
        if !last {
            // Place every cloth's next push where its material now lies.
            for (k, scene) in scenes.iter().enumerate() {
                let next = scene.later[j].placed_on(&sim.scenario, &scene.material, episode.cloth(k));
                params[k] = next.instance_params_with(&later, &scene.material);
                placed[k].push(next);
            }
        }
        state = Some(episode);
    }
    debug_assert!(state.as_ref().is_some_and(|e| e.positions.len() == n * PARTICLES as usize));
    Ok(Crumpled { episode: state.expect("at least one push"), placed, health })
}
