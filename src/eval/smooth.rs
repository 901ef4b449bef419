//! `cloth-gpu smooth`: closes the loop. Each test cloth is re-simulated from its recorded seed and
//! index (and its image re-rendered and compared with the dataset's, byte for byte), then a policy's
//! smoothing motion is executed with the same effector: press at the grab point unprojected onto
//! the table, drag to the drop point, lift, settle. Reported per policy: coverage, corner error,
//! normalised improvement and success rate (coverage ≥ [`SUCCESS_COVERAGE`]).

use super::coverage::{anchor_error, coverage, normalised_improvement};
use crate::cloth;
use crate::dataset::{DatasetDir, Simulated};
use crate::episode::{Batch, Episode, Render, Stage, Stepper};
use crate::infra::gpu_context::GpuContext;
use crate::render::Look;
use crate::scene::Scene;
use crate::sim::layout::InstanceParams;
use crate::sim::scenario::Push;
use crate::sim::SimConfig;
use crate::Result;
use serde::Serialize;

/// Maps the rendered states (their RGB8 images, and depth when rendered) to a trained run's
/// decisions, in their pixels.
pub type ImagePolicy<'a> = dyn FnMut(&Episode) -> Result<Vec<Decision>> + 'a;

/// What a trained run does with one image, in that image's pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Decision {
    /// Grab u, v and drop u, v, px.
    pub motion_px: [f32; 4],
    /// How high the grasp lifts, m (0: a press; only a policy lifts).
    pub lift_m: f32,
    /// It would leave the cloth alone (only a policy stops).
    pub stop: bool,
    /// The policy's probability that no action helps (0 for the pointing networks).
    pub stop_p: f32,
    /// The coverage the policy expects its drag to gain (policies with a gain map).
    pub gain: Option<f32>,
}

/// A cloth counts as smoothed at this coverage or more; it is not acted on again.
pub const SUCCESS_COVERAGE: f32 = 0.95;
/// gym-cloth's threshold, reported beside it.
pub const SUCCESS_COVERAGE_GYM_CLOTH: f32 = 0.92;

/// A pick-and-place action: the motion `[grab_x, grab_y, drop_x, drop_y]`, m, and how high the
/// grasp lifts the material it holds mid-drag, m (`InstanceParams::grip_lift`). A lift of 0 is a
/// press (the paper's push): the material slides over whatever lies below it. A lifting grasp
/// takes a flap off the layer it lies on instead of dragging that layer along, and lays it down
/// at the drop point.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Action {
    pub motion: [f32; 4],
    pub lift_m: f32,
}

pub use crate::sim::scenario::SUPERVISOR_LIFTS;

impl Action {
    /// A pressing drag (every policy's but the supervisor's, which also weighs lifting ones).
    pub fn press(motion: [f32; 4]) -> Self {
        Self { motion, lift_m: 0.0 }
    }

    /// Whether it leaves the cloth alone (grab = drop).
    pub fn stays(&self) -> bool {
        self.motion[..2] == self.motion[2..]
    }
}

/// Who chooses the motion.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Policy {
    /// The trained model, from the current image.
    Model,
    /// The true labels at the first step (undo the last push); then each earlier push undone in
    /// reverse; then the first push's anchor dragged to its place in the flat cloth.
    Oracle,
    /// The algorithmic supervisor ([`super::supervisor`]): from the simulator's state, up to
    /// fourteen candidate drags of visible material to (or past) its place, or of the layer above hidden displaced material
    /// ([`super::supervisor::candidates`]), each tried in the simulator pressed and lifted
    /// ([`SUPERVISOR_LIFTS`]); the one that covers most, or none where none helps.
    Supervisor,
    /// Visible material dragged 1 to 5 cm in a random direction (seeded by the cloth's id and
    /// the step).
    Random,
    /// No motion.
    Nothing,
}

impl Policy {
    /// Every policy, in the order `smooth` runs them.
    pub const ALL: [Policy; 5] = [Policy::Model, Policy::Oracle, Policy::Supervisor, Policy::Random, Policy::Nothing];

    pub fn name(self) -> &'static str {
        match self {
            Self::Model => "model",
            Self::Oracle => "oracle",
            Self::Supervisor => "supervisor",
            Self::Random => "random",
            Self::Nothing => "nothing",
        }
    }
}

impl std::str::FromStr for Policy {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| format!("policies are {}, not {s:?}", Self::ALL.map(Policy::name).join(", ")))
    }
}

/// The episode stage a smoothing run uses, with the test set's settings.
pub struct Smoother<'a> {
    test: DatasetDir,
    /// Each test sample's scene, re-drawn from its seed and index.
    scenes: Vec<Scene>,
    /// Each test cloth's pushes as they were executed ([`Self::replay`] fills them in).
    placed: Vec<Vec<Push>>,
    /// Each test cloth's health over its pushes ([`Self::replay`] fills them in).
    health: Vec<crate::sim::health::Health>,
    stage: Stage<'a>,
    /// The supervisor tells what it can grab by what the camera sees ([`Self::seeing`]).
    sees: bool,
}

impl<'a> Smoother<'a> {
    pub fn new(ctx: &'a GpuContext, test: &DatasetDir, stepper: Stepper) -> Result<Self> {
        Self::with_depth(ctx, test, stepper, false)
    }

    /// A smoother that also renders each state's depth (and mask and uv) when `depth`: what a
    /// policy on rgb+depth sees and `collect` writes.
    pub fn with_depth(ctx: &'a GpuContext, test: &DatasetDir, stepper: Stepper, depth: bool) -> Result<Self> {
        if test.collected {
            return Err(crate::Error::Dataset(format!(
                "{} holds states gathered by `collect`, not cloths to re-simulate: give a dataset made by `generate`",
                test.dir.display()
            )));
        }
        let scenes: Vec<Scene> = test.samples.iter().map(|s| Scene::draw(&test.config, s.seed, s.index)).collect();
        Ok(Self {
            test: test.clone(),
            scenes,
            placed: Vec::new(),
            health: Vec::new(),
            stage: Stage::new(ctx, &test.config, if depth { Render::WithAux } else { Render::Rgb }, stepper)?,
            sees: false,
        })
    }

    fn ids(&self) -> Vec<u64> {
        self.test.samples.iter().map(|s| s.id).collect()
    }

    /// Simulates `params` from `start` and renders each sample in its own atlas slot (by id), as
    /// `generate` did. `progress` hears the share of the batch simulated (0..=1).
    fn run(&self, params: &[InstanceParams], start: &Episode, progress: &mut dyn FnMut(f64)) -> Result<Episode> {
        let ids = self.ids();
        let n = params.len().max(1) as f64;
        let looks: Vec<&Look> = self.scenes[..params.len()].iter().map(|s| &s.look).collect();
        let batch = Batch { params, start: Some(&start.positions), ids: &ids[..params.len()], looks: Some(&looks) };
        self.stage.run(&self.test.config.sim, batch, None, true, &mut |at, p| {
            progress((at as f64 + p.fraction() * p.instances as f64) / n)
        })
    }

    /// Every sample re-simulated from (seed, index) with the dataset's settings, every push of it
    /// in turn.
    pub fn replay(&mut self, progress: &mut dyn FnMut(f64)) -> Result<Episode> {
        let limits = crate::sim::health::HealthLimits::default();
        let crumpled = crate::scene::crumple(
            &self.stage,
            &self.test.config,
            &self.scenes,
            &self.ids(),
            true,
            &limits,
            &mut |share, _| progress(share),
        )?;
        self.placed = crumpled.placed;
        self.health = crumpled.health;
        Ok(crumpled.episode)
    }

    /// Test cloth `k`'s label row as `generate` wrote it (under id `id`), from its crumpled
    /// positions `start`; after [`Self::replay`].
    pub fn label_row(&self, k: usize, id: u64, start: &[[f32; 4]]) -> crate::dataset::LabelRow {
        let (s, placed) = (&self.test.samples[k], self.placed[k].last().expect("a replayed cloth has a push"));
        let sample = Simulated { scene: &self.scenes[k], placed, health: &self.health[k], positions: start };
        crate::dataset::LabelRow::new(id, s.seed, sample, self.test.size, self.test.config.sim.material.thickness)
    }

    /// Test cloth `k`'s material (its size among it).
    pub fn material(&self, k: usize) -> &cloth::Material {
        &self.scenes[k].material
    }

    /// Each test cloth's scene.
    pub fn scenes(&self) -> &[Scene] {
        &self.scenes
    }

    /// Executes one action per cloth from `state`.
    fn act(&self, state: &Episode, motions: &[Action], progress: &mut dyn FnMut(f64)) -> Result<Episode> {
        let params: Vec<InstanceParams> =
            motions.iter().enumerate().map(|(k, m)| self.motion_params(k, state.cloth(k), *m)).collect();
        self.run(&params, state, progress)
    }

    /// Cloth `k`'s push for `action` from `cloth_now` ([`motion_params`]).
    pub fn motion_params(&self, k: usize, cloth_now: &[[f32; 4]], action: Action) -> InstanceParams {
        motion_params(&self.test.config.sim, self.material(k), cloth_now, action)
    }

    /// The smoother whose supervisor grabs only what the camera sees
    /// ([`super::supervisor::seen_in_image`]), not what its particles' layers call on top: for
    /// a smoother made [`Self::with_depth`], whose states carry the aux pass that tells.
    pub fn seeing(mut self) -> Self {
        self.sees = true;
        self
    }

    /// Every candidate the supervisor weighs for each cloth of `state` where `wanted` holds, with
    /// its outcome's coverage ([`Supervisor::weigh_some`]); [`Weighed::best`] is its action.
    pub fn weigh(&self, state: &Episode, wanted: &[bool], progress: &mut dyn FnMut(f64)) -> Result<Vec<Weighed>> {
        self.with_supervisor(state, |s| s.weigh_some(state, wanted, progress))
    }

    /// The supervisor's action for every cloth of `state` ([`Supervisor::actions`]).
    fn supervise(&self, state: &Episode, progress: &mut dyn FnMut(f64)) -> Result<Vec<Action>> {
        self.with_supervisor(state, |s| s.actions(state, progress))
    }

    /// `f` of the test cloths' supervisor for `state`, which leaves a cloth alone at success
    /// coverage.
    fn with_supervisor<R>(&self, state: &Episode, f: impl FnOnce(&Supervisor) -> R) -> R {
        let materials: Vec<&cloth::Material> = self.scenes.iter().map(|s| &s.material).collect();
        let ids = self.ids();
        debug_assert!(!self.sees || state.aux.len() == materials.len(), "a seeing supervisor needs the aux pass");
        let seen: Option<Vec<Vec<bool>>> = (self.sees && state.aux.len() == materials.len()).then(|| {
            (0..materials.len())
                .map(|k| {
                    super::supervisor::seen_in_image(
                        materials[k],
                        state.cloth(k),
                        &self.test.samples[k].camera,
                        self.test.size,
                        &state.aux[k],
                    )
                })
                .collect()
        });
        f(&Supervisor {
            stage: &self.stage,
            sim: &self.test.config.sim,
            materials: &materials,
            ids: &ids,
            done_at: SUCCESS_COVERAGE,
            seen: seen.as_deref(),
        })
    }

    /// Per cloth, whether [`Self::step`] leaves it as it was: already smoothed (coverage ≥
    /// [`SUCCESS_COVERAGE`]), or left alone by its policy (grab = drop).
    pub fn leaves_alone(&self, now: &Episode, motions: &[Action]) -> Vec<bool> {
        (0..motions.len()).map(|k| smoothed(self.material(k), now.cloth(k)) || motions[k].stays()).collect()
    }

    /// Executes `motions` from `now` ([`Self::act`]); a cloth it [leaves alone](Self::leaves_alone)
    /// stays as it was.
    pub fn step(&self, now: &Episode, motions: &[Action], progress: &mut dyn FnMut(f64)) -> Result<Episode> {
        let mut next = self.act(now, motions, progress)?;
        let np = cloth::PARTICLES as usize;
        let alone = self.leaves_alone(now, motions);
        for k in (0..motions.len()).filter(|&k| alone[k]) {
            next.positions[k * np..(k + 1) * np].copy_from_slice(now.cloth(k));
            next.states[k] = now.states[k];
            next.images[k] = now.images[k].clone();
            if let (Some(to), Some(from)) = (next.aux.get_mut(k), now.aux.get(k)) {
                to.clone_from(from);
            }
        }
        Ok(next)
    }

    /// The action a policy chooses for every cloth of `state`; `model` maps images to decisions.
    /// Only the supervisor and a trained policy lift. `progress` hears the share of any simulating the choice takes (the
    /// supervisor's).
    pub fn motions(
        &self,
        policy: Policy,
        step: usize,
        state: &Episode,
        model: &mut ImagePolicy,
        progress: &mut dyn FnMut(f64),
    ) -> Result<Vec<Action>> {
        let motions: Vec<[f32; 4]> = match policy {
            // The only policy that weighs lifting grasps.
            Policy::Supervisor => return self.supervise(state, progress),
            // A policy's own grasp and stop: a stop is a motion that stays (grab = drop).
            Policy::Model => {
                return Ok(model(state)?
                    .into_iter()
                    .zip(&self.test.samples)
                    .map(|(d, s)| {
                        let p = d.motion_px;
                        let (g, to) = (self.test.table_point(s, [p[0], p[1]]), self.test.table_point(s, [p[2], p[3]]));
                        let motion = if d.stop { [g[0], g[1], g[0], g[1]] } else { [g[0], g[1], to[0], to[1]] };
                        Action { motion, lift_m: d.lift_m }
                    })
                    .collect())
            }
            Policy::Oracle if step == 0 => {
                self.test.samples.iter().map(|s| [s.grab_m[0], s.grab_m[1], s.drop_m[0], s.drop_m[1]]).collect()
            }
            // The pushes undone in reverse: each one's material back to where its push started.
            Policy::Oracle if step < self.placed.first().map_or(0, |p| p.len()) => (0..self.test.samples.len())
                .map(|k| {
                    let placed = &self.placed[k][self.placed[k].len() - 1 - step];
                    let q = cloth::mesh::material_point(self.material(k), state.cloth(k), placed.press_rest());
                    [q.x, q.y, placed.start[0], placed.start[1]]
                })
                .collect(),
            // Then the first push's anchor (corner particle, or the press point's material) back
            // to its place.
            Policy::Oracle => (0..self.test.samples.len())
                .map(|k| {
                    let push = &self.scenes[k].push;
                    let q = push.anchor_position(self.material(k), state.cloth(k));
                    [q.x, q.y, push.anchor[0], push.anchor[1]]
                })
                .collect(),
            Policy::Random => (0..self.test.samples.len())
                .map(|k| super::supervisor::random_action(state.cloth(k), self.test.samples[k].id, step as u64))
                .collect(),
            Policy::Nothing => Vec::new(),
        };
        Ok(motions.into_iter().map(Action::press).collect())
    }
}

/// A push from the grab to the drop point. The tether grips the material point of the cloth
/// nearest the grab point (the top layer where layers overlap), in its flat-cloth coordinates,
/// and a lifting grasp raises it over the drag. `material` is the cloth's own.
pub fn motion_params(
    s: &SimConfig,
    material: &cloth::Material,
    cloth_now: &[[f32; 4]],
    action: Action,
) -> InstanceParams {
    let m = action.motion;
    let [cx, cy] = material.corner_xy();
    let (dx, dy) = (m[2] - m[0], m[3] - m[1]);
    let distance = (dx * dx + dy * dy).sqrt().max(1e-4);
    let push = Push::new(&s.scenario, material, 0, 0, [m[0] - cx, m[1] - cy], dy.atan2(dx).to_degrees(), distance);
    let mut prm = push.instance_params_with(s, material);
    let p = grip_particle(material, cloth_now, [m[0], m[1]]);
    [prm.grip_x, prm.grip_y] = material.rest_of(p as u32);
    // Press into the top layer only: on a fold, pressing to the single layer's height would
    // pinch both layers and drag the cloth underneath along.
    let lift = (cloth_now[p][2] - material.thickness).max(0.0);
    prm.press_z += lift;
    prm.hover_z += lift;
    prm.grip_lift = action.lift_m;
    prm
}

/// The supervisor's action for each cloth of `state` from what it weighed ([`Weighed::best`]).
pub fn best_actions(weighed: &[Weighed], state: &Episode) -> Vec<Action> {
    weighed.iter().enumerate().map(|(k, w)| w.best(super::supervisor::stay(state.cloth(k)))).collect()
}

/// What the supervisor found for one cloth: its coverage before, and every candidate it tried
/// (each motion pressed and lifted) with the coverage its outcome reached.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Weighed {
    pub before: f32,
    pub outcomes: Vec<(Action, f32)>,
}

impl Weighed {
    /// The supervisor's action: the first outcome that covers most, if it covers more than
    /// `before`; else grab = drop (left alone) at `stay`.
    pub fn best(&self, stay: [f32; 4]) -> Action {
        let mut best = (self.before, Action::press(stay));
        for &(a, cov) in &self.outcomes {
            if cov > best.0 {
                best = (cov, a);
            }
        }
        best.1
    }

    /// Per candidate motion, in the supervisor's order: its best grasp and that grasp's coverage
    /// (the first lift of the best, as [`Self::best`] breaks ties).
    pub fn per_motion(&self) -> Vec<(Action, f32)> {
        let mut out: Vec<(Action, f32)> = Vec::new();
        for &(a, cov) in &self.outcomes {
            match out.iter_mut().find(|(b, _)| b.motion == a.motion) {
                Some(m) if cov > m.1 => *m = (a, cov),
                Some(_) => {}
                None => out.push((a, cov)),
            }
        }
        out
    }
}

/// The supervisor of a batch of cloths: the stage and settings it simulates its candidates with,
/// each cloth's material and id (`materials[k]`, `ids[k]`), and the coverage at which it leaves
/// a cloth alone.
pub struct Supervisor<'s, 'a> {
    pub stage: &'s Stage<'a>,
    pub sim: &'s SimConfig,
    pub materials: &'s [&'s cloth::Material],
    pub ids: &'s [u64],
    pub done_at: f32,
    /// Per cloth, the particles the camera sees ([`super::supervisor::seen_in_image`]); `None`:
    /// those [`super::supervisor::on_top`] calls on top.
    pub seen: Option<&'s [Vec<bool>]>,
}

impl Supervisor<'_, '_> {
    /// The supervisor's actions: for every cloth, of its candidates
    /// ([`super::supervisor::candidates`]), each pressed and lifted, the one whose outcome,
    /// simulated from `state`, covers most; grab = drop (left alone) where none raises its
    /// coverage or it is at `done_at` already. `progress` hears the share of the candidates
    /// simulated.
    pub fn actions(&self, state: &Episode, progress: &mut dyn FnMut(f64)) -> Result<Vec<Action>> {
        Ok(best_actions(&self.weigh(state, progress)?, state))
    }

    /// Every cloth's candidates (each pressed and lifted) simulated from `state`, with the
    /// coverage each outcome reached ([`Self::actions`] keeps the best); none for a cloth at
    /// `done_at` already.
    pub fn weigh(&self, state: &Episode, progress: &mut dyn FnMut(f64)) -> Result<Vec<Weighed>> {
        self.weigh_some(state, &vec![true; self.materials.len()], progress)
    }

    /// [`Self::weigh`] of the cloths where `wanted` holds; the others, like a cloth at `done_at`,
    /// get no outcomes and cost no simulating (a caller that weighed them unchanged before).
    pub fn weigh_some(&self, state: &Episode, wanted: &[bool], progress: &mut dyn FnMut(f64)) -> Result<Vec<Weighed>> {
        use super::supervisor::{candidates, candidates_seeing};
        let Self { stage, sim, materials, ids, done_at, seen } = *self;
        let n = materials.len();
        assert_eq!(wanted.len(), n, "one wish per cloth");
        let before: Vec<f32> = (0..n).map(|k| coverage(materials[k], state.cloth(k))).collect();
        // A cloth already smoothed is not acted on: it needs no candidates.
        let cands: Vec<Vec<Action>> = (0..n)
            .map(|k| {
                let motions = match seen {
                    _ if before[k] >= done_at || !wanted[k] => Vec::new(),
                    Some(seen) => candidates_seeing(materials[k], state.cloth(k), &seen[k]),
                    None => candidates(materials[k], state.cloth(k)),
                };
                motions
                    .into_iter()
                    .flat_map(|motion| SUPERVISOR_LIFTS.map(|lift_m| Action { motion, lift_m }))
                    .collect()
            })
            .collect();
        let mut weighed: Vec<Weighed> = before.iter().map(|&b| Weighed { before: b, outcomes: Vec::new() }).collect();
        let width = cands.iter().map(Vec::len).max().unwrap_or(0);
        for c in 0..width {
            // Only the cloths with a c-th candidate run: a cloth's outcome does not depend on its
            // batch, so acting on the chosen one later gives exactly the outcome measured here.
            let active: Vec<usize> = (0..n).filter(|&k| c < cands[k].len()).collect();
            let params: Vec<InstanceParams> =
                active.iter().map(|&k| motion_params(sim, materials[k], state.cloth(k), cands[k][c])).collect();
            let start: Vec<[f32; 4]> = active.iter().flat_map(|&k| state.cloth(k).iter().copied()).collect();
            let active_ids: Vec<u64> = active.iter().map(|&k| ids[k]).collect();
            let m = active.len() as f64;
            let batch = Batch { params: &params, start: Some(&start), ids: &active_ids, looks: None };
            let out = stage.run(sim, batch, None, false, &mut |at, p| {
                progress((c as f64 + (at as f64 + p.fraction() * p.instances as f64) / m) / width as f64)
            })?;
            for (j, &k) in active.iter().enumerate() {
                weighed[k].outcomes.push((cands[k][c], coverage(materials[k], out.cloth(j))));
            }
        }
        Ok(weighed)
    }
}

/// Whether a cloth of material `m` counts as smoothed (coverage ≥ [`SUCCESS_COVERAGE`]): it is
/// not acted on again.
pub fn smoothed(m: &cloth::Material, cloth_now: &[[f32; 4]]) -> bool {
    coverage(m, cloth_now) >= SUCCESS_COVERAGE
}

#[cfg(feature = "learn")]
/// A trained run as an [`ImagePolicy`] for images of the test set's size; refused up front when
/// the run takes another size, before any cloth is simulated. A policy on rgb+depth is given each
/// state's height channel beside its image (the smoother must render depth: [`needs_depth`]).
pub fn model_policy<'p>(
    predictor: Option<&'p crate::learn::inference::Predictor>,
    test: &DatasetDir,
) -> Result<Box<ImagePolicy<'p>>> {
    let size = test.size;
    if let Some(p) = predictor {
        p.check_size(size)
            .map_err(|e| crate::Error::Dataset(format!("{e}; {} holds {size}×{size} ones", test.dir.display())))?;
    }
    Ok(Box::new(move |state: &Episode| {
        let p = predictor.ok_or_else(|| crate::Error::InvalidArgument("no model".into()))?;
        if !needs_depth(Some(p)) {
            let refs: Vec<&[u8]> = state.images.iter().map(|i| i.as_slice()).collect();
            return p.decide(&refs, size);
        }
        if state.aux.len() != state.images.len() {
            return Err(crate::Error::InvalidArgument("the policy sees depth: render the states with it".into()));
        }
        let rgbh: Vec<Vec<u8>> = state
            .images
            .iter()
            .zip(&state.aux)
            .map(|(rgb, aux)| {
                let depth: Vec<f32> = aux.iter().map(|a| a[0]).collect();
                crate::learn::data::with_height(rgb, &crate::learn::data::height_channel(&depth))
            })
            .collect();
        let refs: Vec<&[u8]> = rgbh.iter().map(|i| i.as_slice()).collect();
        p.decide(&refs, size)
    }))
}

#[cfg(feature = "learn")]
/// Whether the run sees depth, so the states it acts on must be rendered with it.
pub fn needs_depth(predictor: Option<&crate::learn::inference::Predictor>) -> bool {
    predictor.is_some_and(|p| p.card.inputs == crate::learn::policy::PolicyInputs::RgbDepth)
}

/// How many re-simulated cloths of `start` render to exactly their dataset image; warns about the
/// others (a dataset made by another revision of the simulator or renderer).
pub fn replay_identical(test: &DatasetDir, start: &Episode) -> Result<usize> {
    let mut identical = 0;
    for (s, img) in test.samples.iter().zip(&start.images) {
        if test.load_image(s)? == *img {
            identical += 1;
        }
    }
    if identical < test.samples.len() {
        log::warn!(
            "{} of {} re-simulated cloths do not render to their dataset image",
            test.samples.len() - identical,
            test.samples.len()
        );
    }
    Ok(identical)
}

/// A grasp at most this far from the cloth's corner (xy, m) takes the corner, as a pinch at a
/// free corner would; farther away it takes the material under the effector.
pub const CORNER_SNAP: f32 = 0.010;

/// The particle a grasp at `at` holds: the nearest corner when one lies within [`CORNER_SNAP`],
/// else the particle nearest in xy, preferring the top layer (among particles within one cell of
/// the nearest, the highest). `m` is the cloth's material (its cells).
pub fn grip_particle(m: &cloth::Material, cloth_now: &[[f32; 4]], at: [f32; 2]) -> usize {
    let d2 = |q: &[f32; 4]| (q[0] - at[0]).powi(2) + (q[1] - at[1]).powi(2);
    let corner = crate::sim::scenario::PushOrigin::corner_particles()
        .min_by(|&a, &b| d2(&cloth_now[a]).total_cmp(&d2(&cloth_now[b])));
    if let Some(c) = corner.filter(|&c| d2(&cloth_now[c]) <= CORNER_SNAP * CORNER_SNAP) {
        return c;
    }
    let nearest = cloth_now.iter().map(d2).fold(f32::MAX, f32::min);
    let reach = (nearest.sqrt() + m.longer_cell()).powi(2);
    (0..cloth_now.len())
        .filter(|&p| d2(&cloth_now[p]) <= reach)
        .max_by(|&a, &b| cloth_now[a][2].total_cmp(&cloth_now[b][2]))
        .unwrap_or(0)
}

/// Normalised improvement is averaged over cloths at least this far from flat (1 − coverage):
/// nearer flat it divides by almost nothing.
pub const CRUMPLED: f32 = 0.02;

/// Means over a subset of the test cloths.
#[derive(Clone, Debug, Serialize)]
pub struct Subset {
    pub samples: usize,
    pub mean_coverage_before: f32,
    pub mean_coverage_after: f32,
    pub success_rate: f32,
}

/// One policy's results over the test set.
#[derive(Clone, Debug, Serialize)]
pub struct PolicyReport {
    pub policy: Policy,
    /// The same over the cloths whose push held (corner error ≤ 1 cm); the rest sprang back
    /// after the push and lie flatter from the start.
    pub push_held: Subset,
    /// Cloths the normalised improvement is averaged over (coverage before ≤ 1 − [`CRUMPLED`]).
    pub crumpled: usize,
    /// Mean coverage before and after each step (index 0: before any motion).
    pub mean_coverage: Vec<f32>,
    pub mean_corner_error_mm: Vec<f32>,
    /// Mean normalised improvement after the last step.
    pub mean_improvement: f32,
    /// Share of cloths at coverage ≥ 0.95 after the last step, and at ≥ 0.92.
    pub success_rate: f32,
    pub success_rate_092: f32,
    /// Mean steps a cloth that ends at coverage ≥ 0.95 took to get there (0 when it started
    /// there); `None` when none did.
    pub mean_steps_to_success: Option<f32>,
    /// Per sample: (id, coverage before, coverage after the last step).
    pub per_sample: Vec<(u64, f32, f32)>,
}

impl std::fmt::Display for PolicyReport {
    /// One line: coverage and corner error before and after, improvement, success.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let last = self.mean_coverage.len() - 1;
        write!(
            f,
            "{:>10?}: coverage {:.3} -> {:.3}, corner error {:.1} -> {:.1} mm, improvement {:.2}, success {:.0}% (at 0.92: {:.0}%)",
            self.policy,
            self.mean_coverage[0],
            self.mean_coverage[last],
            self.mean_corner_error_mm[0],
            self.mean_corner_error_mm[last],
            self.mean_improvement,
            100.0 * self.success_rate,
            100.0 * self.success_rate_092
        )
    }
}

impl PolicyReport {
    /// `push_held[k]`: whether cloth k's corner stayed within 1 cm of where the push left it;
    /// `scenes[k]`: its scene (its corner error is its first push's anchor's).
    pub fn from_states(policy: Policy, ids: &[u64], push_held: &[bool], scenes: &[Scene], states: &[Episode]) -> Self {
        let n = ids.len();
        let cov: Vec<Vec<f32>> =
            states.iter().map(|b| (0..n).map(|k| coverage(&scenes[k].material, b.cloth(k))).collect()).collect();
        let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len().max(1) as f32;
        let corner: Vec<f32> = states
            .iter()
            .map(|b| {
                mean(
                    &(0..n)
                        .map(|k| 1e3 * anchor_error(&scenes[k].material, b.cloth(k), &scenes[k].push))
                        .collect::<Vec<_>>(),
                )
            })
            .collect();
        let (first, last) = (&cov[0], &cov[cov.len() - 1]);
        let improvement: Vec<f32> = first
            .iter()
            .zip(last)
            .filter(|(a, _)| **a <= 1.0 - CRUMPLED)
            .map(|(a, b)| normalised_improvement(*a, *b))
            .collect();
        let ok: Vec<usize> = (0..n).filter(|&k| push_held[k]).collect();
        let push_held = Subset {
            samples: ok.len(),
            mean_coverage_before: mean(&ok.iter().map(|&k| first[k]).collect::<Vec<_>>()),
            mean_coverage_after: mean(&ok.iter().map(|&k| last[k]).collect::<Vec<_>>()),
            success_rate: ok.iter().filter(|&&k| last[k] >= SUCCESS_COVERAGE).count() as f32 / ok.len().max(1) as f32,
        };
        Self {
            policy,
            push_held,
            crumpled: improvement.len(),
            mean_coverage: cov.iter().map(|c| mean(c)).collect(),
            mean_corner_error_mm: corner,
            mean_improvement: mean(&improvement),
            success_rate: last.iter().filter(|c| **c >= SUCCESS_COVERAGE).count() as f32 / n.max(1) as f32,
            mean_steps_to_success: {
                let steps: Vec<f32> = (0..n)
                    .filter(|&k| last[k] >= SUCCESS_COVERAGE)
                    .map(|k| cov.iter().position(|c| c[k] >= SUCCESS_COVERAGE).unwrap_or(0) as f32)
                    .collect();
                (!steps.is_empty()).then(|| mean(&steps))
            },
            success_rate_092: last.iter().filter(|c| **c >= SUCCESS_COVERAGE_GYM_CLOTH).count() as f32
                / n.max(1) as f32,
            per_sample: ids.iter().zip(first.iter().zip(last)).map(|(id, (a, b))| (*id, *a, *b)).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grip_prefers_the_top_layer() {
        let paper = cloth::Material::default();
        let rest_xy = |i, j| paper.rest_xy(i, j);
        let mut x = paper.flat();
        // Lay the corner particle on top of particle (3, 3).
        let under = rest_xy(3, 3);
        x[0] = [under[0] + 0.0002, under[1], 0.0015, 1.0];
        assert_eq!(grip_particle(&paper, &x, under), 0);
        assert_eq!(grip_particle(&paper, &x, rest_xy(10, 12)), cloth::particle_index(10, 12) as usize);
        // Any corner snaps, not only the paper's: the top-right one, 3 mm off.
        let n = cloth::GRID_N - 1;
        let tr = rest_xy(n, n);
        assert_eq!(grip_particle(&paper, &x, [tr[0] - 0.003, tr[1]]), cloth::particle_index(n, n) as usize);
    }
}
