//! A batch of smoothing episodes stepped together: what the Python vector environment wraps.
//!
//! Env `i` after [`SmoothingEnv::reset`] with seed `s` holds sample `i` of
//! `generate --seed s` with the same preset, pushes and size: the same scene, crumpled by the same
//! pushes, rendered to the same bytes. Its later episodes are samples `i + N`, `i + 2N`, … of the
//! same seed (N envs), so a run is reproducible from its seed alone.
//!
//! One step executes one pick-and-place per env, as `smooth` does ([`motion_params`]): press (or
//! lift) at the grab point unprojected onto the table, drag to the drop point, settle; every env
//! in one batched simulator call, then one render. An action whose grab equals its drop leaves
//! its cloth alone (the supervisor's "stop").

use crate::cloth::{Material, PARTICLES};
use crate::config::{Config, Preset};
use crate::episode::{Batch, Episode, Render, Stage, Stepper};
use crate::eval::coverage::coverage;
use crate::eval::smooth::{motion_params, Action, Supervisor};
use crate::infra::gpu_context::GpuContext;
use crate::render::{Look, Shading};
use crate::scene::Scene;
use crate::sim::health::{assess, flags_text, Health, HealthLimits};
use crate::sim::layout::InstanceParams;
use crate::{Error, Result};
use glam::Vec3;

/// Highest lift an action may ask for, m (the supervisor's highest is 0.025).
pub const MAX_LIFT_M: f32 = 0.05;

/// Numbers per action: grab u, v and drop u, v as fractions of the image side (the labels'
/// axes: u rightwards, v downwards), then the lift height in m (0: a press).
pub const ACTION_DIM: usize = 5;

/// One env's action.
pub type EnvAction = [f32; ACTION_DIM];

/// What the envs are made of.
#[derive(Clone, Debug)]
pub struct EnvSpec {
    /// The settings (solver, material, camera, randomisation); the preset, shading, pushes and
    /// image side below override its own where given.
    pub config: Config,
    pub preset: Option<Preset>,
    /// The preset's default when `None` (as `generate` chooses it).
    pub shading: Option<Shading>,
    pub pushes: Option<u32>,
    /// Image side, px.
    pub size: Option<u32>,
    /// Also render depth and the cloth mask (one extra pass).
    pub aux: bool,
    /// An episode ends (truncated) after this many steps.
    pub max_steps: u32,
    /// An episode ends (terminated) at this coverage or more.
    pub success_coverage: f32,
    pub stepper: Stepper,
}

impl EnvSpec {
    /// The config the envs run: `generate`'s for the same preset, shading, pushes and size.
    pub fn resolved(&self) -> Result<Config> {
        let mut c = self.config.clone();
        c.choose_scenes(self.preset, self.shading);
        c.pushes = self.pushes.unwrap_or(c.pushes);
        c.render.size = self.size.unwrap_or(c.render.size);
        c.validate()?;
        if self.max_steps == 0 {
            return Err(Error::InvalidArgument("max_steps must be at least 1".into()));
        }
        if !(self.success_coverage > 0.0 && self.success_coverage <= 1.0) {
            return Err(Error::InvalidArgument(format!(
                "success_coverage must lie in (0, 1], not {}",
                self.success_coverage
            )));
        }
        Ok(c)
    }
}

/// What one [`SmoothingEnv::step`] did, per env.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StepOutcome {
    /// Coverage after the step minus before it (0 for an env that was reset).
    pub reward: Vec<f32>,
    /// Coverage reached the success threshold.
    pub terminated: Vec<bool>,
    /// The episode ran `max_steps` steps without terminating.
    pub truncated: Vec<bool>,
    /// The env ended its episode at the step before, ignored its action and started a new one.
    pub reset: Vec<bool>,
}

/// `num_envs` cloths, each in its own smoothing episode.
pub struct SmoothingEnv<'a> {
    spec: EnvSpec,
    config: Config,
    stage: Stage<'a>,
    num_envs: usize,
    seed: u64,
    /// Per env: its scene and sample id (its index in the seed's stream).
    scenes: Vec<Scene>,
    ids: Vec<u64>,
    /// Per env: episodes begun since the last reset (the first is 1).
    episodes: Vec<u64>,
    /// Per env: steps taken in its episode.
    steps: Vec<u32>,
    coverage: Vec<f32>,
    health: Vec<Health>,
    /// Per env: its episode ended at the last step; the next step starts a new one.
    ended: Vec<bool>,
    /// Wall time of the last reset or step: simulating, rendering, s.
    timing: (f64, f64),
    state: Option<Episode>,
}

impl<'a> SmoothingEnv<'a> {
    /// `num_envs` envs on `ctx`; call [`Self::reset`] before stepping.
    pub fn new(ctx: &'a GpuContext, spec: EnvSpec, num_envs: usize) -> Result<Self> {
        if num_envs == 0 {
            return Err(Error::InvalidArgument("num_envs must be at least 1".into()));
        }
        let config = spec.resolved()?;
        let render = if spec.aux { Render::WithAux } else { Render::Rgb };
        let stage = Stage::new(ctx, &config, render, spec.stepper)?;
        Ok(Self {
            spec,
            config,
            stage,
            num_envs,
            seed: 0,
            scenes: Vec::new(),
            ids: Vec::new(),
            episodes: vec![0; num_envs],
            steps: vec![0; num_envs],
            coverage: vec![0.0; num_envs],
            health: Vec::new(),
            ended: vec![false; num_envs],
            timing: (0.0, 0.0),
            state: None,
        })
    }

    pub fn num_envs(&self) -> usize {
        self.num_envs
    }

    pub fn size(&self) -> u32 {
        self.config.render.size
    }

    /// The config the envs run (preset, pushes and size resolved).
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// Who steps the simulation, once `auto` is decided.
    pub fn stepper(&self) -> Stepper {
        self.stage.stepper().stepper
    }

    /// Starts every env's first episode from `seed`: env `i` shows sample `i`. On failure the
    /// envs stay as they were.
    pub fn reset(&mut self, seed: u64) -> Result<()> {
        let all: Vec<usize> = (0..self.num_envs).collect();
        let fresh = self.crumple_next(&all, seed, &vec![0; self.num_envs])?;
        self.seed = seed;
        self.episodes = vec![0; self.num_envs];
        self.timing = (0.0, 0.0);
        self.commit(&all, fresh);
        Ok(())
    }

    /// The next episode of each env of `envs` (sample `i + N × episodes[i]` of `seed`), crumpled
    /// together; nothing of the envs changes until [`Self::commit`].
    fn crumple_next(&self, envs: &[usize], seed: u64, episodes: &[u64]) -> Result<Restart> {
        let n = self.num_envs as u64;
        let ids: Vec<u64> = envs.iter().map(|&i| i as u64 + n * episodes[i]).collect();
        let scenes: Vec<Scene> = ids.iter().map(|&id| Scene::draw(&self.config, seed, id)).collect();
        let limits = HealthLimits::default();
        let crumpled = crate::scene::crumple(&self.stage, &self.config, &scenes, &ids, true, &limits, &mut |_, _| {})?;
        Ok(Restart { ids, scenes, health: crumpled.health, episode: crumpled.episode })
    }

    /// Puts the new episodes of `envs` in place: scenes, ids, cloths, images, health, coverage.
    /// `envs` is in env order (every env, for a reset).
    fn commit(&mut self, envs: &[usize], fresh: Restart) {
        let Restart { ids, scenes, health, episode } = fresh;
        self.timing.0 += episode.simulate_s;
        self.timing.1 += episode.render_s;
        for (j, &i) in envs.iter().enumerate() {
            self.episodes[i] += 1;
            self.steps[i] = 0;
            self.ended[i] = false;
            self.coverage[i] = coverage(&scenes[j].material, episode.cloth(j));
        }
        if envs.len() == self.num_envs {
            // Every env anew: the batch is the state, moved in whole.
            (self.ids, self.scenes, self.health, self.state) = (ids, scenes, health, Some(episode));
            return;
        }
        splice(self.state.as_mut().expect("a state to put the episodes in"), &episode, envs);
        for (((&i, id), scene), h) in envs.iter().zip(ids).zip(scenes).zip(health) {
            (self.ids[i], self.scenes[i], self.health[i]) = (id, scene, h);
        }
    }

    fn state(&self) -> Result<&Episode> {
        self.state.as_ref().ok_or_else(|| Error::InvalidArgument("call reset before using the envs".into()))
    }

    /// Refuses a batch of actions that is not one finite action in the action space per env.
    pub fn check_actions(&self, actions: &[EnvAction]) -> Result<()> {
        if actions.len() != self.num_envs {
            return Err(Error::InvalidArgument(format!(
                "{} actions for {} envs: give one per env, shape ({}, {ACTION_DIM})",
                actions.len(),
                self.num_envs,
                self.num_envs
            )));
        }
        for (i, a) in actions.iter().enumerate() {
            if a.iter().any(|v| !v.is_finite()) {
                return Err(Error::InvalidArgument(format!("env {i}: the action {a:?} is not finite")));
            }
            if a[..4].iter().any(|v| !(0.0..=1.0).contains(v)) {
                return Err(Error::InvalidArgument(format!(
                    "env {i}: grab and drop are fractions of the image side in [0, 1], not {:?}",
                    &a[..4]
                )));
            }
            if !(0.0..=MAX_LIFT_M).contains(&a[4]) {
                return Err(Error::InvalidArgument(format!(
                    "env {i}: the lift is a height in [0, {MAX_LIFT_M}] m, not {}",
                    a[4]
                )));
            }
        }
        Ok(())
    }

    /// One step of every env: an env whose episode ended at the step before starts its next
    /// (its action is ignored: gymnasium's next-step autoreset); every other executes its action.
    /// A refused batch (see [`Self::check_actions`]) changes nothing.
    pub fn step(&mut self, actions: &[EnvAction]) -> Result<StepOutcome> {
        self.state()?;
        self.check_actions(actions)?;
        let n = self.num_envs;
        let restarting: Vec<usize> = (0..n).filter(|&i| self.ended[i]).collect();
        let before = self.coverage.clone();
        let size = self.size();
        let z = self.config.sim.material.thickness;
        let motions: Vec<Action> = (0..n)
            .map(|i| {
                let cam = &self.scenes[i].look.camera;
                let at = |u: f32, v: f32| {
                    let p = cam.unproject_to_plane([u * size as f32, v * size as f32], size, z);
                    [p.x, p.y]
                };
                let (g, d) = (at(actions[i][0], actions[i][1]), at(actions[i][2], actions[i][3]));
                Action { motion: [g[0], g[1], d[0], d[1]], lift_m: actions[i][4] }
            })
            .collect();
        let acting: Vec<usize> = (0..n).filter(|&i| !self.ended[i] && !motions[i].stays()).collect();
        // Both simulations run before anything changes: a failure leaves the envs as they were.
        let acted = if acting.is_empty() {
            None
        } else {
            let state = self.state()?;
            let params: Vec<InstanceParams> = acting
                .iter()
                .map(|&i| motion_params(&self.config.sim, &self.scenes[i].material, state.cloth(i), motions[i]))
                .collect();
            let start: Vec<[f32; 4]> = acting.iter().flat_map(|&i| state.cloth(i).iter().copied()).collect();
            let ids: Vec<u64> = acting.iter().map(|&i| self.ids[i]).collect();
            let looks: Vec<&Look> = acting.iter().map(|&i| &self.scenes[i].look).collect();
            let batch = Batch { params: &params, start: Some(&start), ids: &ids, looks: Some(&looks) };
            Some(self.stage.run(&self.config.sim, batch, None, true, &mut |_, _| {})?)
        };
        let restart = if restarting.is_empty() {
            None
        } else {
            Some(self.crumple_next(&restarting, self.seed, &self.episodes)?)
        };
        self.timing = (0.0, 0.0);
        if let Some(next) = acted {
            self.timing = (next.simulate_s, next.render_s);
            let limits = HealthLimits::default();
            for (j, &i) in acting.iter().enumerate() {
                let now = assess(&self.config.sim, &self.scenes[i].material, &limits, &next.states[j], next.cloth(j));
                self.health[i] = now;
                self.coverage[i] = coverage(&self.scenes[i].material, next.cloth(j));
            }
            splice(self.state.as_mut().expect("checked above"), &next, &acting);
        }
        if let Some(fresh) = restart {
            self.commit(&restarting, fresh);
        }
        let mut out = StepOutcome::default();
        for (i, was) in before.iter().enumerate() {
            let reset = restarting.contains(&i);
            if !reset {
                self.steps[i] += 1;
            }
            let terminated = !reset && self.coverage[i] >= self.spec.success_coverage;
            let truncated = !reset && !terminated && self.steps[i] >= self.spec.max_steps;
            self.ended[i] = terminated || truncated;
            out.reward.push(if reset { 0.0 } else { self.coverage[i] - was });
            out.terminated.push(terminated);
            out.truncated.push(truncated);
            out.reset.push(reset);
        }
        Ok(out)
    }

    /// The supervisor's action for every env's current state, in the action space's units (a
    /// stop is grab = drop, also at the success coverage). It weighs its candidates in the
    /// simulator, so it costs up to 14 × 3 simulated pushes per env. A point it chose outside the
    /// image (a random scene's drop past the frame) is clamped to the image's edge, so that action
    /// is not exactly the one it scored.
    pub fn expert_actions(&self) -> Result<Vec<EnvAction>> {
        let state = self.state()?;
        let materials: Vec<&Material> = self.scenes.iter().map(|s| &s.material).collect();
        let done_at = self.spec.success_coverage;
        let sup = Supervisor {
            stage: &self.stage,
            sim: &self.config.sim,
            materials: &materials,
            ids: &self.ids,
            done_at,
            seen: None,
        };
        let chosen = sup.actions(state, &mut |_| {})?;
        let size = self.size();
        let z = self.config.sim.material.thickness;
        Ok(chosen
            .iter()
            .zip(&self.scenes)
            .map(|(a, s)| {
                let px = |x: f32, y: f32| s.look.camera.project(Vec3::new(x, y, z), size).map(|p| p / size as f32);
                let (g, d) = (px(a.motion[0], a.motion[1]), px(a.motion[2], a.motion[3]));
                let clamp = |v: f32| v.clamp(0.0, 1.0);
                if a.stays() {
                    [clamp(g[0]), clamp(g[1]), clamp(g[0]), clamp(g[1]), 0.0]
                } else {
                    [clamp(g[0]), clamp(g[1]), clamp(d[0]), clamp(d[1]), a.lift_m]
                }
            })
            .collect())
    }

    /// Every env's RGB image, env-major, `num_envs × size × size × 3`.
    pub fn rgb(&self) -> Result<Vec<u8>> {
        Ok(self.state()?.images.concat())
    }

    /// Every env's depth along the optical axis (m), `num_envs × size × size`; needs `aux`.
    pub fn depth(&self) -> Result<Vec<f32>> {
        self.aux_channel(0, |d| d)
    }

    /// Every env's cloth mask (1 on the cloth, 0 on the table), `num_envs × size × size`; needs
    /// `aux`.
    pub fn mask(&self) -> Result<Vec<u8>> {
        self.aux_channel(3, |m| u8::from(m >= 0.5))
    }

    fn aux_channel<T>(&self, c: usize, f: impl Fn(f32) -> T) -> Result<Vec<T>> {
        let state = self.state()?;
        if !self.spec.aux {
            return Err(Error::InvalidArgument(
                "the envs render no depth or mask: ask for them when making them".into(),
            ));
        }
        Ok(state.aux.iter().flat_map(|img| img.iter().map(|p| f(p[c]))).collect())
    }

    /// Wall time the last reset or step spent simulating and rendering, s.
    pub fn timing(&self) -> (f64, f64) {
        self.timing
    }

    /// Every env's coverage now.
    pub fn coverage(&self) -> &[f32] {
        &self.coverage
    }

    /// Every env's sample id (its index in the seed's stream: what `generate` names it).
    pub fn sample_ids(&self) -> &[u64] {
        &self.ids
    }

    /// Every env's steps in its episode.
    pub fn steps(&self) -> &[u32] {
        &self.steps
    }

    /// Every env's health flags after its last simulated motion ("" when healthy).
    pub fn health_flags(&self) -> Vec<String> {
        self.health.iter().map(|h| flags_text(&h.flags)).collect()
    }
}

/// New episodes, crumpled but not yet in place.
struct Restart {
    ids: Vec<u64>,
    scenes: Vec<Scene>,
    health: Vec<Health>,
    episode: Episode,
}

/// Copies cloths `envs[j]` of `into` from cloth `j` of `from`: positions, state, image and aux.
fn splice(into: &mut Episode, from: &Episode, envs: &[usize]) {
    let np = PARTICLES as usize;
    for (j, &i) in envs.iter().enumerate() {
        into.positions[i * np..(i + 1) * np].copy_from_slice(from.cloth(j));
        into.states[i] = from.states[j];
        into.images[i] = from.images[j].clone();
        if !from.aux.is_empty() {
            into.aux[i] = from.aux[j].clone();
        }
    }
}
