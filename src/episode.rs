//! The episode stage every command shares: simulate a batch of cloths (from flat, or from given
//! positions) and render each one, in chunks the device holds. `generate`, `smooth` and the
//! maintainer tools all go through [`Stage::run`].
//!
//! The simulation steps either on the wgpu device (the WGSL kernels) or with the plain-Rust
//! reference on every core ([`Stepper`]); both give the same bits (the test suite holds them
//! there), and the renderer draws from a GPU buffer either way.

use crate::cloth::PARTICLES;
use crate::config::Config;
use crate::infra::gpu_context::GpuContext;
use crate::infra::progress::ChunkProgress;
use crate::render::{ClothRenderer, Item, Look};
use crate::sim::gpu::{Simulator, SUBMIT_STEPS};
use crate::sim::layout::{InstanceParams, InstanceState};
use crate::sim::{cpu, SimConfig};
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::time::Instant;
use wgpu::util::DeviceExt;

/// Which processor steps the simulation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum Stepper {
    /// The WGSL kernels on a hardware GPU. On a software adapter, whichever of the two a short
    /// measurement at start-up finds faster (lavapipe's speed swings ~4× with the CPU; plain Rust's
    /// does not).
    #[default]
    Auto,
    /// The WGSL kernels on the wgpu adapter.
    Gpu,
    /// The plain-Rust reference, one cloth per core at a time.
    Cpu,
}

impl Stepper {
    /// Its name as `--stepper` and the JSON outputs spell it.
    pub fn name(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Gpu => "gpu",
            Self::Cpu => "cpu",
        }
    }
}

/// The stepper a run uses once `Auto` is decided, and why (also one entry of the stepper cache).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct StepperChoice {
    pub stepper: Stepper,
    pub reason: String,
}

/// A simulated and rendered batch, on the CPU.
#[derive(Clone, Debug)]
pub struct Episode {
    /// `PARTICLES` positions per instance, instance-major, m (w = 1).
    pub positions: Vec<[f32; 4]>,
    pub states: Vec<InstanceState>,
    /// RGB8 images, `size × size`, one per instance (empty without a renderer).
    pub images: Vec<Vec<u8>>,
    /// Per pixel: depth along the optical axis (m), flat-cloth u and v (0..1), 1 on the cloth
    /// (0 on the table); one per image when the stage renders them (`Render::WithAux`).
    pub aux: Vec<Vec<[f32; 4]>>,
    /// Substeps the longest-running chunk executed.
    pub substeps: u32,
    /// Wall time simulating and rendering, s.
    pub simulate_s: f64,
    pub render_s: f64,
}

impl Episode {
    pub fn cloth(&self, k: usize) -> &[[f32; 4]] {
        &self.positions[k * PARTICLES as usize..(k + 1) * PARTICLES as usize]
    }
}

/// What a stage renders.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Render {
    Off,
    Rgb,
    /// RGB, and each pixel's depth, flat-cloth coordinates and cloth mask.
    WithAux,
}

/// The simulator, the renderer (when images are wanted) and the chosen stepper.
pub struct Stage<'a> {
    ctx: &'a GpuContext,
    sim: Simulator,
    renderer: Option<ClothRenderer>,
    choice: StepperChoice,
    threads: usize,
}

/// The cloths one [`Stage::run`] simulates: instance `k` has `params[k]`, starts from its
/// particles in `start` (flat when `None`), takes the atlas slot of `ids[k]` and the look
/// `looks[k]`.
#[derive(Clone, Copy)]
pub struct Batch<'b> {
    pub params: &'b [InstanceParams],
    pub start: Option<&'b [[f32; 4]]>,
    pub ids: &'b [u64],
    pub looks: Option<&'b [&'b Look]>,
}

impl<'a> Stage<'a> {
    /// A stage with `config`'s renderer (none with `Render::Off`); `stepper` decides who steps.
    pub fn new(ctx: &'a GpuContext, config: &Config, render: Render, stepper: Stepper) -> Result<Self> {
        let sim = Simulator::new(ctx);
        let renderer = match render {
            Render::Off => None,
            r => Some(ClothRenderer::new(ctx, &config.render, r == Render::WithAux)?),
        };
        let threads = crate::infra::machine::threads();
        let choice = match stepper {
            Stepper::Auto if ctx.is_software() => remembered_or_measured(ctx, &sim, &config.sim, threads)?,
            Stepper::Auto => StepperChoice { stepper: Stepper::Gpu, reason: "hardware GPU".into() },
            s => StepperChoice { stepper: s, reason: "chosen with --stepper".into() },
        };
        log::info!("stepping on {:?}: {}", choice.stepper, choice.reason);
        Ok(Self { ctx, sim, renderer, choice, threads })
    }

    pub fn stepper(&self) -> &StepperChoice {
        &self.choice
    }

    /// Most instances one chunk holds (the simulator's and the renderer's buffers).
    pub fn max_chunk(&self) -> usize {
        self.sim.max_chunk
    }

    /// Simulates the batch's `params` from `start` (flat when `None`) to the end, or for at most
    /// `limit` substeps, and renders instance `k` with `looks[k]` (the settings' look when `None`)
    /// in the atlas slot of `ids[k]` (an image does not depend on the rest of its batch); with
    /// `draw` false nothing is rendered (a state on the way to the one wanted).
    /// `progress(instances in finished chunks, chunk)` is called as the simulation goes.
    pub fn run(
        &self,
        cfg: &SimConfig,
        batch: Batch<'_>,
        limit: Option<u32>,
        draw: bool,
        progress: &mut dyn FnMut(usize, ChunkProgress),
    ) -> Result<Episode> {
        let Batch { params, start, ids, looks } = batch;
        let np = PARTICLES as usize;
        if ids.len() != params.len()
            || start.is_some_and(|x| x.len() != params.len() * np)
            || looks.is_some_and(|l| l.len() != params.len())
        {
            return Err(Error::InvalidArgument(format!(
                "{} instances, {} ids, {} start positions, {} looks",
                params.len(),
                ids.len(),
                start.map_or(0, |x| x.len()),
                looks.map_or(0, |l| l.len())
            )));
        }
        let mut out = Episode {
            positions: Vec::with_capacity(params.len() * np),
            states: Vec::new(),
            images: Vec::new(),
            aux: Vec::new(),
            substeps: 0,
            simulate_s: 0.0,
            render_s: 0.0,
        };
        let mut at = 0;
        for chunk in params.chunks(self.sim.max_chunk) {
            let x0 = start.map(|x| &x[at * np..(at + chunk.len()) * np]);
            let t = Instant::now();
            let mut report = |p: ChunkProgress| progress(at, p);
            let (positions, states, substeps, buffer) = match self.choice.stepper {
                Stepper::Cpu => {
                    let out = cpu::run_parallel(cfg, chunk, x0, limit, self.threads, &mut report)?;
                    (out.positions, out.states, out.substeps, None)
                }
                _ => {
                    let run = self.sim.run_chunk(self.ctx, cfg, chunk, x0, limit, &mut report)?;
                    (run.read_positions(self.ctx)?, run.read_states(self.ctx)?, run.substeps, Some(run))
                }
            };
            out.simulate_s += t.elapsed().as_secs_f64();
            if let Some(renderer) = self.renderer.as_ref().filter(|_| draw) {
                let t = Instant::now();
                let look = |k: usize| looks.map_or(renderer.default_look(), |l| l[at + k]);
                let np = PARTICLES as usize;
                let items: Vec<Item> = (0..chunk.len())
                    .map(|k| Item {
                        instance: k,
                        id: ids[at + k],
                        look: look(k),
                        size: chunk[k].cloth_size(),
                        cloth: Some(&positions[k * np..(k + 1) * np]),
                    })
                    .collect();
                let drawn = match &buffer {
                    // Zero-copy: the simulator's own position buffer is what the renderer reads.
                    Some(run) => renderer.render_items(self.ctx, run.positions(), &items)?,
                    None => renderer.render_items(self.ctx, &self.upload(&positions), &items)?,
                };
                for d in drawn {
                    out.images.push(d.rgb);
                    out.aux.extend(d.aux);
                }
                out.render_s += t.elapsed().as_secs_f64();
            }
            out.positions.extend(positions);
            out.states.extend(states);
            out.substeps = out.substeps.max(substeps);
            at += chunk.len();
        }
        Ok(out)
    }

    /// Positions stepped on the CPU, as a vertex buffer for the renderer.
    fn upload(&self, positions: &[[f32; 4]]) -> wgpu::Buffer {
        self.ctx.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("CPU-stepped positions"),
            contents: bytemuck::cast_slice(positions),
            usage: wgpu::BufferUsages::STORAGE,
        })
    }
}

/// The choice made on this machine before (same build, adapter, CPU and cores), or a new
/// measurement, remembered in `$XDG_CACHE_HOME/cloth-gpu/stepper.json` (else `~/.cache/…`):
/// every run then takes the same stepper and skips the measurement. Delete the file to measure
/// again; a cache that cannot be read or written only costs the measurement.
fn remembered_or_measured(ctx: &GpuContext, sim: &Simulator, cfg: &SimConfig, threads: usize) -> Result<StepperChoice> {
    let key = format!(
        "{} {} | {} | {}",
        env!("CARGO_PKG_VERSION"),
        option_env!("CLOTH_GPU_GIT_COMMIT").unwrap_or("unknown"),
        ctx.describe(),
        crate::infra::machine::Machine::this().describe()
    );
    let path = std::env::var_os("XDG_CACHE_HOME")
        .map(std::path::PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| std::path::Path::new(&h).join(".cache")))
        .map(|d| d.join("cloth-gpu").join("stepper.json"));
    // The cache: the choice by build, adapter and machine.
    let mut known: std::collections::BTreeMap<String, StepperChoice> = path
        .as_ref()
        .and_then(|p| std::fs::read(p).ok())
        .and_then(|b| serde_json::from_slice(&b).ok())
        .unwrap_or_default();
    if let (Some(known), Some(p)) = (known.get(&key).filter(|c| c.stepper != Stepper::Auto), &path) {
        return Ok(StepperChoice {
            stepper: known.stepper,
            reason: format!("measured before on this machine ({}): {}", p.display(), known.reason),
        });
    }
    let choice = measure(ctx, sim, cfg, threads)?;
    if let Some(p) = &path {
        known.insert(key, choice.clone());
        let written = std::fs::create_dir_all(p.parent().expect("a file in a folder")).is_ok()
            && crate::infra::io::write_atomic(p, serde_json::to_string_pretty(&known).expect("serialises").as_bytes())
                .is_ok();
        if !written {
            log::info!("could not remember the stepper in {}", p.display());
        }
    }
    Ok(choice)
}

/// Cloths and substeps of the start-up measurement: one submission of the GPU schedule.
const PROBE_CLOTHS: usize = 32;

/// Times the same short run on both steppers (after the GPU's pipelines have compiled) and picks
/// the faster. Both give the same bits, so the choice changes only the speed.
fn measure(ctx: &GpuContext, sim: &Simulator, cfg: &SimConfig, threads: usize) -> Result<StepperChoice> {
    let cloths = PROBE_CLOTHS.min(sim.max_chunk);
    let (_, params) = cfg.reference_batch(0, 0..cloths as u64);
    let limit = Some(SUBMIT_STEPS);
    // Warm-up: first dispatches compile on lavapipe.
    sim.run_chunk(ctx, cfg, &params[..1], None, Some(1), &mut |_| {})?;
    let t = Instant::now();
    sim.run_chunk(ctx, cfg, &params, None, limit, &mut |_| {})?.read_states(ctx)?;
    let gpu = t.elapsed().as_secs_f64();
    let t = Instant::now();
    cpu::run_parallel(cfg, &params, None, limit, threads, &mut |_| {})?;
    let cpu = t.elapsed().as_secs_f64();
    let (stepper, faster) = if cpu < gpu { (Stepper::Cpu, gpu / cpu) } else { (Stepper::Gpu, cpu / gpu) };
    Ok(StepperChoice {
        stepper,
        reason: format!("software adapter; {cloths} cloths × {SUBMIT_STEPS} substeps took {:.0} ms on it and {:.0} ms in Rust on {threads} threads ({faster:.1}× faster)", 1e3 * gpu, 1e3 * cpu),
    })
}
