//! The simulator's GPU pipelines, one module per kernel family, each beside its WGSL: the
//! self-collision hash grid ([`grid`]), the XPBD substep with its contacts ([`solve`]), the layer
//! gather ([`layers`]) and the check ([`check`]). Bindings are declared once per layout
//! ([`bindings`]); [`chunk`] allocates one chunk's buffers; [`Simulator::run_chunk`] records the
//! substeps in submissions and retires the cloths that are done.

pub mod bindings;
pub mod check;
mod chunk;
pub mod grid;
mod kernel;
pub mod layers;
pub mod solve;

pub use chunk::SimChunk;
pub use kernel::shader_source;
pub use solve::ConstraintKernel;

use super::layout::{InstanceParams, InstanceState, PassUniform, StepUniform};
use super::{SimConfig, SimOutput};
use crate::cloth::{self, HASH_CAPACITY, LAYER_LIST_WORDS, PARTICLES};
use crate::infra::gpu_context::GpuContext;
use crate::infra::progress::ChunkProgress;
use crate::{Error, Result};
use chunk::{ChunkBindings, HASH_CELLS};
use wgpu::util::DeviceExt;

/// Substeps recorded into one submission; the host reads the done flags between submissions.
pub const SUBMIT_STEPS: u32 = 64;
/// Threads per workgroup of the per-particle kernels (emitted into the shaders as PARTICLE_THREADS).
const WORKGROUP: u32 = 128;
/// Cloths per workgroup of the per-cloth kernels (emitted as CLOTHS_PER_GROUP).
const CLOTHS_PER_GROUP: u32 = 16;
const VEC4: u64 = 16;

/// A kernel (family) of the substep schedule, for measuring what each costs (`cloth-gpu dev
/// substep-cost --per-kernel`): [`Simulator::repeat`] dispatches it twice where it runs once.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Kernel {
    /// `clear` and `insert` of the hash grid (on rebuilding substeps).
    Grid,
    /// `step_motion`.
    Motion,
    /// The constraint passes.
    Constraints,
    /// The layer gather (`gather_build` or `gather`).
    Gather,
    /// `collide`.
    Collide,
    /// `effector`.
    Effector,
}

/// All simulation pipelines, built once per process.
pub struct Simulator {
    /// Dispatch this kernel twice in every substep: its cost is the difference in wall time. For
    /// measurements only: repeated, `collide` queues particles twice for `effector`, so the
    /// results differ.
    pub repeat: Option<Kernel>,
    grid: grid::GridPipeline,
    solve: solve::SolvePipeline,
    layers: layers::LayerPipeline,
    check: check::CheckPipeline,
    /// Largest number of instances one chunk may hold on this device.
    pub max_chunk: usize,
    pub kernel: ConstraintKernel,
    uniform_stride: u64,
    /// The constraint passes' edges, concatenated, and one `PassUniform` per pass.
    edges: wgpu::Buffer,
    passes: wgpu::Buffer,
    pass_count: u32,
}

impl Simulator {
    /// The pipelines, with the constraint kernel suited to the adapter.
    pub fn new(ctx: &GpuContext) -> Self {
        Self::with_kernel(ctx, ConstraintKernel::for_adapter(ctx))
    }

    pub fn with_kernel(ctx: &GpuContext, kernel: ConstraintKernel) -> Self {
        let l = &ctx.limits;
        let binding = l.max_storage_buffer_binding_size.min(l.max_buffer_size);
        // The biggest per-instance buffers decide how many instances fit in one binding.
        let per_instance = [
            PARTICLES as u64 * VEC4,
            HASH_CELLS * HASH_CAPACITY as u64 * 4,
            PARTICLES as u64 * LAYER_LIST_WORDS as u64 * 4,
            cloth::EDGES as u64 * 4,
            std::mem::size_of::<InstanceParams>() as u64,
        ];
        let by_memory = per_instance.iter().map(|b| binding / b).min().unwrap_or(1);
        let by_dispatch = l.max_compute_workgroups_per_dimension as u64 * WORKGROUP as u64 / PARTICLES as u64;
        let max_chunk = by_memory.min(by_dispatch).min(l.max_compute_workgroups_per_dimension as u64).max(1) as usize;
        let align = l.min_uniform_buffer_offset_alignment as u64;
        let uniform_stride = (std::mem::size_of::<StepUniform>() as u64).div_ceil(align) * align;
        log::debug!("simulator: at most {max_chunk} instances per chunk, constraint kernel {kernel:?}");
        let constraint_passes = cloth::constraint_passes();
        let mut edges: Vec<[u32; 2]> = Vec::new();
        let mut pass_data = Vec::new();
        for pass in &constraint_passes {
            pass_data.push(PassUniform {
                offset: edges.len() as u32,
                count: pass.edges.len() as u32,
                kind: pass.kind,
                along_y: pass.along_y as u32,
            });
            edges.extend(&pass.edges);
        }
        let dev = &ctx.device;
        let edges = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("constraint edges"),
            contents: bytemuck::cast_slice(&edges),
            usage: wgpu::BufferUsages::STORAGE,
        });
        let passes = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("constraint passes"),
            contents: bytemuck::cast_slice(&pass_data),
            usage: wgpu::BufferUsages::STORAGE,
        });
        Self {
            repeat: None,
            grid: grid::GridPipeline::new(dev),
            solve: solve::SolvePipeline::new(dev, kernel),
            layers: layers::LayerPipeline::new(dev),
            check: check::CheckPipeline::new(dev),
            max_chunk,
            kernel,
            uniform_stride,
            edges,
            passes,
            pass_count: constraint_passes.len() as u32,
        }
    }

    /// Simulates any number of instances, chunked to the device's limits, and reads them back.
    /// `progress` receives each chunk's instance count when it is done.
    pub fn run(
        &self,
        ctx: &GpuContext,
        cfg: &SimConfig,
        params: &[InstanceParams],
        progress: &mut dyn FnMut(u64),
    ) -> Result<SimOutput> {
        let mut out = SimOutput {
            positions: Vec::with_capacity(params.len() * PARTICLES as usize),
            states: Vec::new(),
            substeps: 0,
        };
        for chunk in params.chunks(self.max_chunk) {
            let sim = self.run_chunk(ctx, cfg, chunk, None, None, &mut |_| {})?;
            out.positions.extend(sim.read_positions(ctx)?);
            out.states.extend(sim.read_states(ctx)?);
            out.substeps = out.substeps.max(sim.substeps);
            progress(chunk.len() as u64);
        }
        Ok(out)
    }

    /// Simulates one chunk (at most `max_chunk` instances) to the end, or for at most `limit`
    /// substeps, and keeps it on the GPU. It starts flat unless `start` gives the positions.
    /// `progress` hears after each submission.
    pub fn run_chunk(
        &self,
        ctx: &GpuContext,
        cfg: &SimConfig,
        params: &[InstanceParams],
        start: Option<&[[f32; 4]]>,
        limit: Option<u32>,
        progress: &mut dyn FnMut(ChunkProgress),
    ) -> Result<SimChunk> {
        cfg.validate()?;
        let n = params.len();
        if n == 0 || n > self.max_chunk {
            return Err(Error::InvalidArgument(format!("a chunk holds 1..={} instances, not {n}", self.max_chunk)));
        }
        let mut c = chunk::allocate(self, ctx, cfg, params, start)?;
        let b = chunk::bind(self, ctx, &c);
        let max_steps = cfg.max_substeps(params).min(limit.unwrap_or(u32::MAX));
        let state_bytes = (n * std::mem::size_of::<InstanceState>()) as u64;
        let state_staging = ctx.staging_buffer(state_bytes);
        let mut running: Vec<u32> = (0..n as u32).collect();
        // The step uniforms of one submission, written in place each time.
        let mut uniforms = vec![0u8; c.buffer("step_u").size() as usize];
        let mut step = 0u32;
        while step < max_steps {
            let t_record = std::time::Instant::now();
            let count = SUBMIT_STEPS.min(max_steps - step);
            let enc = self.record(ctx, cfg, (&c, &b), step..step + count, &running, &mut uniforms);
            let recorded = t_record.elapsed();
            ctx.queue.submit([enc.finish()]);
            step += count;
            let bytes = ctx.read_buffer_via(&c.state, &state_staging, state_bytes)?;
            log::debug!(
                "substeps {}..{step}: {} running, recorded in {:.1} ms, ran in {:.1} ms",
                step - count,
                running.len(),
                recorded.as_secs_f64() * 1e3,
                (t_record.elapsed() - recorded).as_secs_f64() * 1e3
            );
            let states: &[InstanceState] = bytemuck::cast_slice(&bytes);
            let (finished, still): (Vec<u32>, Vec<u32>) = running.iter().partition(|&&k| states[k as usize].done != 0);
            if !finished.is_empty() {
                self.retire(ctx, cfg, &c, &b, step, &finished);
            }
            running = still;
            progress(ChunkProgress {
                substeps: step,
                max_substeps: max_steps,
                done: (n - running.len()) as u32,
                instances: n as u32,
            });
            if running.is_empty() {
                break;
            }
        }
        c.substeps = step;
        Ok(c)
    }

    /// Records `substeps` of chunk `c` (bound by `b`) over the `running` cloths (their list and
    /// the step uniforms, staged in `data`, are written here) into one command encoder.
    fn record(
        &self,
        ctx: &GpuContext,
        cfg: &SimConfig,
        (c, b): (&SimChunk, &ChunkBindings),
        substeps: std::ops::Range<u32>,
        running: &[u32],
        data: &mut [u8],
    ) -> wgpu::CommandEncoder {
        let (step, count) = (substeps.start, substeps.len() as u32);
        let na = running.len() as u32;
        let uniform = c.buffer("step_u");
        for j in 0..=count {
            let u = StepUniform { step: step + j, dt: cfg.dt, running: na, collide: cfg.collides(step + j) as u32 };
            let at = (j as u64 * self.uniform_stride) as usize;
            data[at..at + 16].copy_from_slice(bytemuck::bytes_of(&u));
        }
        ctx.queue.write_buffer(uniform, 0, data);
        ctx.queue.write_buffer(c.buffer("running"), 0, bytemuck::cast_slice(running));
        let gather_size = c.buffer("gather_size");
        let particle_groups = (na * PARTICLES).div_ceil(WORKGROUP);
        let constraint_groups = self.kernel.workgroups(na);
        let cloth_groups = na.div_ceil(CLOTHS_PER_GROUP);
        let cell_groups = (na * HASH_CELLS as u32).div_ceil(WORKGROUP);
        let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("substeps") });
        {
            let mut pass = enc
                .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("substeps"), timestamp_writes: None });
            // Group 1 is written by `schedule` and `schedule_effector` alone; the other pipelines
            // leave it unused.
            pass.set_bind_group(1, &b.sizes, &[]);
            if step == 0 {
                // Every edge's compression slack, from the start positions, once (the first
                // submission's uniform 0 lists every cloth).
                pass.set_bind_group(0, &b.solve[0], &[0]);
                pass.set_pipeline(&self.solve.slack);
                pass.dispatch_workgroups(cloth_groups, 1, 1);
            }
            let times = |k: Kernel| if self.repeat == Some(k) { 2 } else { 1 };
            for j in 0..count {
                let s = step + j;
                let parity = (s % 2) as usize;
                let off = [(j as u64 * self.uniform_stride) as u32];
                // The grid, and with it the gather's queue, is kept between rebuilds.
                let rebuild = cfg.rebuilds_grid(s);
                if rebuild {
                    pass.set_bind_group(0, &b.grid[parity], &off);
                    for _ in 0..times(Kernel::Grid) {
                        pass.set_pipeline(&self.grid.clear);
                        pass.dispatch_workgroups(cell_groups, 1, 1);
                        pass.set_pipeline(&self.grid.insert);
                        pass.dispatch_workgroups(particle_groups, 1, 1);
                    }
                }
                pass.set_bind_group(0, &b.solve[parity], &off);
                pass.set_pipeline(&self.solve.motion);
                for _ in 0..times(Kernel::Motion) {
                    pass.dispatch_workgroups(cloth_groups, 1, 1);
                }
                pass.set_pipeline(&self.solve.constraints);
                for _ in 0..times(Kernel::Constraints) {
                    pass.dispatch_workgroups(constraint_groups, 1, 1);
                }
                if cfg.collides(s) {
                    pass.set_bind_group(0, &b.layers[parity], &off);
                    if rebuild {
                        pass.set_pipeline(&self.layers.mark);
                        pass.dispatch_workgroups(particle_groups, 1, 1);
                        pass.set_pipeline(&self.layers.schedule);
                        pass.dispatch_workgroups(1, 1, 1);
                    }
                    // A rebuild also lists each queued particle's layer candidates.
                    pass.set_pipeline(if rebuild { &self.layers.gather_build } else { &self.layers.gather });
                    for _ in 0..times(Kernel::Gather) {
                        pass.dispatch_workgroups_indirect(gather_size, layers::GATHER_SIZE_OFFSET);
                    }
                    pass.set_bind_group(0, &b.solve[parity], &off);
                }
                pass.set_pipeline(&self.solve.collide);
                for _ in 0..times(Kernel::Collide) {
                    pass.dispatch_workgroups(particle_groups, 1, 1);
                }
                // The particles `collide` queued near the effector (the schedule takes the queue's
                // count and resets it, so it runs once).
                pass.set_bind_group(0, &b.layers[parity], &off);
                pass.set_pipeline(&self.layers.schedule_effector);
                pass.dispatch_workgroups(1, 1, 1);
                pass.set_bind_group(0, &b.solve[parity], &off);
                pass.set_pipeline(&self.solve.effector);
                for _ in 0..times(Kernel::Effector) {
                    pass.dispatch_workgroups_indirect(gather_size, layers::EFFECTOR_SIZE_OFFSET);
                }
                if (s + 1).is_multiple_of(cfg.check_interval) {
                    let off_after = [((j + 1) as u64 * self.uniform_stride) as u32];
                    pass.set_pipeline(&self.check.pipeline);
                    pass.set_bind_group(0, &b.check[1 - parity], &off_after);
                    pass.dispatch_workgroups(na, 1, 1);
                }
            }
        }
        enc
    }

    /// Retires the cloths `finished` after `step` substeps: their stretch is relaxed, and since they
    /// are never dispatched again both position buffers get their final positions (the ping-pong
    /// stops for them).
    fn retire(&self, ctx: &GpuContext, cfg: &SimConfig, c: &SimChunk, b: &ChunkBindings, step: u32, finished: &[u32]) {
        let (latest, other) = (&c.pos[(step % 2) as usize], &c.pos[1 - (step % 2) as usize]);
        let cloth_bytes = PARTICLES as u64 * VEC4;
        let mut enc =
            ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("retire cloths") });
        if cfg.relax_iterations > 0 {
            // Relax the stretch they were left with, in their latest positions (the bind group of
            // the other parity writes those), over the finished ones only: the list and the
            // uniform are rewritten before the next submission anyway.
            let u = StepUniform { step, dt: cfg.dt, running: finished.len() as u32, collide: 0 };
            ctx.queue.write_buffer(c.buffer("step_u"), 0, bytemuck::bytes_of(&u));
            ctx.queue.write_buffer(c.buffer("running"), 0, bytemuck::cast_slice(finished));
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("stretch relaxation"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&self.solve.relax);
            pass.set_bind_group(0, &b.solve[1 - (step % 2) as usize], &[0]);
            pass.dispatch_workgroups((finished.len() as u32).div_ceil(CLOTHS_PER_GROUP), 1, 1);
        }
        for &k in finished {
            enc.copy_buffer_to_buffer(latest, k as u64 * cloth_bytes, other, k as u64 * cloth_bytes, cloth_bytes);
        }
        ctx.queue.submit([enc.finish()]);
    }
}
