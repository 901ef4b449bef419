//! The simulator's GPU pipelines: the self-collision hash grid, the XPBD substep (with its
//! once-per-run edge slack and its effector pass), the layer gather, the check, and the stretch
//! relaxation of cloths that are done.
//! One struct per pipeline; [`SimChunk`] owns the buffers of one chunk of instances.

use super::layout::{InstanceParams, InstanceState, PassUniform, SolveUniform, StepMotion, StepUniform};
use super::{initial_positions, SimConfig, SimOutput};
use crate::cloth::{self, HASH_CAPACITY, HASH_DIM, LAYER_LIST_WORDS, PARTICLES};
use crate::gpu::GpuContext;
use crate::{Error, Result};
use wgpu::util::DeviceExt;

/// Substeps recorded into one submission; the host reads the done flags between submissions.
pub const SUBMIT_STEPS: u32 = 64;
/// Threads per workgroup of the per-particle kernels (emitted into the shaders as PARTICLE_THREADS).
const WORKGROUP: u32 = 128;
/// Cloths per workgroup of the per-cloth constraint kernel (emitted as CLOTHS_PER_GROUP).
const CLOTHS_PER_GROUP: u32 = 16;
const HASH_CELLS: u64 = (HASH_DIM * HASH_DIM) as u64;
const VEC4: u64 = 16;
const UNIFORM_SIZE: u64 = 16;

/// Full WGSL source of a simulation shader: shared constants and structs, common functions, body.
pub fn shader_source(body: &str) -> String {
    format!(
        "const CLOTHS_PER_GROUP: u32 = {CLOTHS_PER_GROUP}u;\n{}{}const PARTICLE_THREADS: u32 = {WORKGROUP}u;\n{}\n{}\n{}\n{}\n{}\n{}\n{}\n{}",
        cloth::wgsl_constants(),
        super::cpu::wgsl_constants(),
        InstanceParams::wgsl(),
        InstanceState::wgsl(),
        StepMotion::wgsl(),
        StepUniform::wgsl(),
        SolveUniform::wgsl(),
        PassUniform::wgsl(),
        include_str!("../../shaders/sim_common.wgsl"),
        body
    )
}

fn module(device: &wgpu::Device, label: &str, body: &str) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(shader_source(body).into()),
    })
}

fn storage(binding: u32, read_only: bool) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    }
}

/// A 16-byte uniform read through a dynamic offset (the step).
fn dynamic_uniform(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: true,
            min_binding_size: wgpu::BufferSize::new(UNIFORM_SIZE),
        },
        count: None,
    }
}

fn uniform_binding(binding: u32, buffer: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding { buffer, offset: 0, size: wgpu::BufferSize::new(UNIFORM_SIZE) }),
    }
}

fn pipeline(device: &wgpu::Device, label: &str, layout: &wgpu::BindGroupLayout, module: &wgpu::ShaderModule, entry: &str) -> wgpu::ComputePipeline {
    pipeline_groups(device, label, &[layout], module, entry)
}

/// [`pipeline`] for an entry point that reads more than one bind group (`layouts`, in group order).
fn pipeline_groups(device: &wgpu::Device, label: &str, layouts: &[&wgpu::BindGroupLayout], module: &wgpu::ShaderModule, entry: &str) -> wgpu::ComputePipeline {
    let groups: Vec<Option<&wgpu::BindGroupLayout>> = layouts.iter().map(|l| Some(*l)).collect();
    let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor { label: Some(label), bind_group_layouts: &groups, immediate_size: 0 });
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(label),
        layout: Some(&pl),
        module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    })
}

/// Binds `uniforms` (16-byte uniforms) first, then `buffers` as storage, in binding order.
fn bind(device: &wgpu::Device, label: &str, layout: &wgpu::BindGroupLayout, uniforms: &[&wgpu::Buffer], buffers: &[&wgpu::Buffer]) -> wgpu::BindGroup {
    let mut entries: Vec<wgpu::BindGroupEntry> = uniforms.iter().enumerate().map(|(k, u)| uniform_binding(k as u32, u)).collect();
    for (k, b) in buffers.iter().enumerate() {
        entries.push(wgpu::BindGroupEntry { binding: (uniforms.len() + k) as u32, resource: b.as_entire_binding() });
    }
    device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(label), layout, entries: &entries })
}

/// Clears and fills the self-collision hash grid.
pub struct GridPipeline {
    layout: wgpu::BindGroupLayout,
    clear: wgpu::ComputePipeline,
    insert: wgpu::ComputePipeline,
}

impl GridPipeline {
    pub fn new(device: &wgpu::Device) -> Self {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("grid layout"),
            entries: &[dynamic_uniform(0), storage(1, true), storage(2, true), storage(3, false), storage(4, false), storage(5, false), storage(6, true), storage(7, false)],
        });
        let m = module(device, "sim_grid.wgsl", include_str!("../../shaders/sim_grid.wgsl"));
        Self {
            clear: pipeline(device, "grid clear", &layout, &m, "clear"),
            insert: pipeline(device, "grid insert", &layout, &m, "insert"),
            layout,
        }
    }
}

/// How the constraint passes are parallelised. Both give bit-identical results (the edges of a
/// pass share no particle, so their order within a pass changes nothing).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ConstraintKernel {
    /// One workgroup per cloth, a pass's edges across its threads, a barrier between passes: for
    /// GPUs.
    Workgroup,
    /// One invocation per cloth, every pass in turn: no barriers, and SIMD lanes run different
    /// cloths in lockstep. About 15 % faster per substep on lavapipe (2 cores).
    PerCloth,
}

impl ConstraintKernel {
    /// The faster kind for this adapter: per cloth on a CPU (software) adapter, else per workgroup.
    pub fn for_adapter(ctx: &GpuContext) -> Self {
        if ctx.is_software() {
            Self::PerCloth
        } else {
            Self::Workgroup
        }
    }

    fn entry_point(self) -> &'static str {
        match self {
            Self::Workgroup => "constraints",
            Self::PerCloth => "constraints_per_cloth",
        }
    }

    /// Workgroups that cover `instances` cloths.
    fn workgroups(self, instances: u32) -> u32 {
        match self {
            Self::Workgroup => instances,
            Self::PerCloth => instances.div_ceil(CLOTHS_PER_GROUP),
        }
    }
}

/// One XPBD substep: each cloth's effector and clock (`step_motion`), predict and the constraint passes
/// (the kernel `ConstraintKernel` names), then contacts (one thread per particle, and one per
/// queued particle near the effector); also each edge's compression slack once per run and the
/// stretch relaxation of cloths that are done; one layout.
pub struct SolvePipeline {
    layout: wgpu::BindGroupLayout,
    motion: wgpu::ComputePipeline,
    constraints: wgpu::ComputePipeline,
    collide: wgpu::ComputePipeline,
    effector: wgpu::ComputePipeline,
    relax: wgpu::ComputePipeline,
    slack: wgpu::ComputePipeline,
}

/// Whether each storage buffer of the solve layout is read-only, in binding order from 2 (the
/// order of `storage` in `run_chunk`): params, state, positions in, velocities, predicted,
/// positions out, edges, passes, running, start positions, layer results, step motion, queue,
/// queue info, edge slack.
const SOLVE_STORAGE: [bool; 15] = [true, true, true, false, false, false, true, true, true, true, true, false, false, false, false];

/// The most storage buffers one simulation kernel binds (the solve layout's; the others bind
/// fewer): a device must allow this many per shader stage ([`GpuContext::new`] checks).
pub const STORAGE_BUFFERS_PER_STAGE: u32 = SOLVE_STORAGE.len() as u32;

fn solve_layout_entries() -> Vec<wgpu::BindGroupLayoutEntry> {
    let solve_uniform = wgpu::BindGroupLayoutEntry {
        binding: 1,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: wgpu::BufferSize::new(UNIFORM_SIZE) },
        count: None,
    };
    let mut entries = vec![dynamic_uniform(0), solve_uniform];
    entries.extend(SOLVE_STORAGE.iter().enumerate().map(|(k, &read_only)| storage(2 + k as u32, read_only)));
    entries
}

impl SolvePipeline {
    pub fn new(device: &wgpu::Device, kernel: ConstraintKernel) -> Self {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("solve layout"),
            entries: &solve_layout_entries(),
        });
        let m = module(device, "sim_solve.wgsl", include_str!("../../shaders/sim_solve.wgsl"));
        Self {
            constraints: pipeline(device, kernel.entry_point(), &layout, &m, kernel.entry_point()),
            motion: pipeline(device, "step motion", &layout, &m, "step_motion"),
            collide: pipeline(device, "collide", &layout, &m, "collide"),
            effector: pipeline(device, "effector contact", &layout, &m, "effector"),
            relax: pipeline(device, "stretch relaxation", &layout, &m, "relax"),
            slack: pipeline(device, "edge slack", &layout, &m, "edge_slack"),
            layout,
        }
    }
}

/// The layer gather on the particles that need it: `mark` queues them, `schedule` writes the
/// indirect dispatch size, `gather_build` lists each queued particle's layer candidates and gathers
/// over them at a grid rebuild, `gather` over the kept lists on the other layer passes
/// (sim_layers.wgsl).
pub struct LayerPipeline {
    layout: wgpu::BindGroupLayout,
    /// The schedules' second group: the indirect dispatch sizes they write (the gather's at byte
    /// 0, written by `schedule`, and the solve pipeline's `effector`'s at byte 12, by
    /// `schedule_effector`).
    size_layout: wgpu::BindGroupLayout,
    mark: wgpu::ComputePipeline,
    schedule: wgpu::ComputePipeline,
    /// Sizes `effector`'s dispatch to the particles `collide` queued.
    schedule_effector: wgpu::ComputePipeline,
    gather_build: wgpu::ComputePipeline,
    gather: wgpu::ComputePipeline,
}

impl LayerPipeline {
    pub fn new(device: &wgpu::Device) -> Self {
        let mut entries = vec![dynamic_uniform(0)];
        entries.extend((1..=8).map(|b| storage(b, true)));
        entries.extend((9..=11).map(|b| storage(b, false)));
        entries.extend((12..=13).map(|b| storage(b, false)));
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some("layer layout"), entries: &entries });
        let size_layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some("dispatch sizes layout"), entries: &[storage(0, false)] });
        let m = module(device, "sim_layers.wgsl", include_str!("../../shaders/sim_layers.wgsl"));
        Self {
            mark: pipeline(device, "layer mark", &layout, &m, "mark"),
            schedule: pipeline_groups(device, "layer schedule", &[&layout, &size_layout], &m, "schedule"),
            schedule_effector: pipeline_groups(device, "effector schedule", &[&layout, &size_layout], &m, "schedule_effector"),
            gather_build: pipeline(device, "layer gather and lists", &layout, &m, "gather_build"),
            gather: pipeline(device, "layer gather", &layout, &m, "gather"),
            layout,
            size_layout,
        }
    }
}

/// Speed and health check, and the settle decision.
pub struct CheckPipeline {
    layout: wgpu::BindGroupLayout,
    pipeline: wgpu::ComputePipeline,
}

impl CheckPipeline {
    pub fn new(device: &wgpu::Device) -> Self {
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("check layout"),
            entries: &[dynamic_uniform(0), storage(1, true), storage(2, false), storage(3, true), storage(4, true), storage(5, true), storage(6, false), storage(7, true)],
        });
        let m = module(device, "sim_check.wgsl", include_str!("../../shaders/sim_check.wgsl"));
        Self { pipeline: pipeline(device, "check", &layout, &m, "check"), layout }
    }
}

/// All simulation pipelines, built once per process.
pub struct Simulator {
    grid: GridPipeline,
    solve: SolvePipeline,
    layers: LayerPipeline,
    check: CheckPipeline,
    /// Largest number of instances one chunk may hold on this device.
    pub max_chunk: usize,
    pub kernel: ConstraintKernel,
    uniform_stride: u64,
    /// The constraint passes' edges, concatenated, and one `PassUniform` per pass.
    edges: wgpu::Buffer,
    passes: wgpu::Buffer,
    pass_count: u32,
}

/// The GPU buffers of one chunk of instances, kept on the GPU after the run so later stages (the
/// renderer) can read the positions where they are.
pub struct SimChunk {
    pub instances: usize,
    /// Substeps executed.
    pub substeps: u32,
    pos: [wgpu::Buffer; 2],
    vel: wgpu::Buffer,
    state: wgpu::Buffer,
    _pred: wgpu::Buffer,
    _anchor: wgpu::Buffer,
    _params: wgpu::Buffer,
    _grid_count: wgpu::Buffer,
    _grid_slot: wgpu::Buffer,
    _grid_span: wgpu::Buffer,
    _grid_overflow: wgpu::Buffer,
    _layers: [wgpu::Buffer; 5],
    _motion: wgpu::Buffer,
    _slack: wgpu::Buffer,
}

impl SimChunk {
    /// The buffer holding the latest positions (`vec4<f32>` per particle, instance-major).
    pub fn positions(&self) -> &wgpu::Buffer {
        &self.pos[(self.substeps % 2) as usize]
    }

    pub fn read_positions(&self, ctx: &GpuContext) -> Result<Vec<[f32; 4]>> {
        let bytes = ctx.read_buffer(self.positions(), self.instances as u64 * PARTICLES as u64 * VEC4)?;
        Ok(bytemuck::cast_slice(&bytes).to_vec())
    }

    pub fn read_velocities(&self, ctx: &GpuContext) -> Result<Vec<[f32; 4]>> {
        let bytes = ctx.read_buffer(&self.vel, self.instances as u64 * PARTICLES as u64 * VEC4)?;
        Ok(bytemuck::cast_slice(&bytes).to_vec())
    }

    pub fn read_states(&self, ctx: &GpuContext) -> Result<Vec<InstanceState>> {
        let bytes = ctx.read_buffer(&self.state, (self.instances * std::mem::size_of::<InstanceState>()) as u64)?;
        Ok(bytemuck::cast_slice(&bytes).to_vec())
    }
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
            pass_data.push(PassUniform { offset: edges.len() as u32, count: pass.edges.len() as u32, kind: pass.kind, _pad: 0 });
            edges.extend(&pass.edges);
        }
        let dev = &ctx.device;
        let edges = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some("constraint edges"), contents: bytemuck::cast_slice(&edges), usage: wgpu::BufferUsages::STORAGE });
        let passes = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some("constraint passes"), contents: bytemuck::cast_slice(&pass_data), usage: wgpu::BufferUsages::STORAGE });
        Self {
            grid: GridPipeline::new(dev),
            solve: SolvePipeline::new(dev, kernel),
            layers: LayerPipeline::new(dev),
            check: CheckPipeline::new(dev),
            max_chunk,
            kernel,
            uniform_stride,
            edges,
            passes,
            pass_count: constraint_passes.len() as u32,
        }
    }

    /// Simulates any number of instances, chunked to the device's limits, and reads them back.
    pub fn run(&self, ctx: &GpuContext, cfg: &SimConfig, params: &[InstanceParams], progress: &mut dyn FnMut(u64)) -> Result<SimOutput> {
        let mut out = SimOutput { positions: Vec::with_capacity(params.len() * PARTICLES as usize), states: Vec::new(), substeps: 0 };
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
    /// `progress` receives the substep count after each submission.
    pub fn run_chunk(
        &self,
        ctx: &GpuContext,
        cfg: &SimConfig,
        params: &[InstanceParams],
        start: Option<&[[f32; 4]]>,
        limit: Option<u32>,
        progress: &mut dyn FnMut(u32),
    ) -> Result<SimChunk> {
        cfg.validate()?;
        let n = params.len();
        if n == 0 || n > self.max_chunk {
            return Err(Error::InvalidParameter(format!("a chunk holds 1..={} instances, not {n}", self.max_chunk)));
        }
        let dev = &ctx.device;
        let init = |label: &str, contents: &[u8], usage: wgpu::BufferUsages| {
            dev.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage })
        };
        let store = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
        let x0: Vec<[f32; 4]> = match start {
            Some(x) if x.len() == n * PARTICLES as usize => x.to_vec(),
            Some(x) => return Err(Error::InvalidParameter(format!("{} start positions for {n} instances", x.len()))),
            None => params.iter().flat_map(initial_positions).collect(),
        };
        let v0 = vec![[0f32; 4]; x0.len()];
        let pos = [init("positions A", bytemuck::cast_slice(&x0), store | wgpu::BufferUsages::VERTEX), init("positions B", bytemuck::cast_slice(&x0), store | wgpu::BufferUsages::VERTEX)];
        let vel = init("velocities", bytemuck::cast_slice(&v0), store);
        let pred = init("predicted positions", bytemuck::cast_slice(&x0), store);
        let anchor = init("settle anchors", bytemuck::cast_slice(&x0), store);
        // Compression is measured against the cloth as the motion found it.
        let start_pos = init("start positions", bytemuck::cast_slice(&x0), wgpu::BufferUsages::STORAGE);
        let params_buf = init("instance params", bytemuck::cast_slice(params), store);
        let state = init("instance state", bytemuck::cast_slice(&vec![InstanceState::default(); n]), store);
        let grid_count = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("grid counts"), size: n as u64 * HASH_CELLS * 4, usage: store, mapped_at_creation: false });
        let grid_slot = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("grid slots"),
            size: n as u64 * HASH_CELLS * HASH_CAPACITY as u64 * 4,
            usage: store,
            mapped_at_creation: false,
        });
        let grid_span = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("grid spans"), size: n as u64 * HASH_CELLS * 8, usage: store, mapped_at_creation: false });
        let particles = n as u64 * PARTICLES as u64;
        let slack = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("edge slack"), size: n as u64 * cloth::EDGES as u64 * 4, usage: store, mapped_at_creation: false });
        let motion = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("step motion"), size: (n * std::mem::size_of::<StepMotion>()) as u64, usage: store, mapped_at_creation: false });
        let layer_out = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("layer separations"), size: particles * VEC4, usage: store, mapped_at_creation: false });
        // Per cloth, whether a hash cell or a layer list ever overflowed (wgpu zero-initialises it).
        let grid_overflow = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("grid overflow flags"), size: n as u64 * 4, usage: store, mapped_at_creation: false });
        // The layer gather's queue, then the effector's: each particle at most once in each.
        let layer_queue = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("layer and effector queues"), size: 2 * particles * 4, usage: store, mapped_at_creation: false });
        // Per gather queue slot, the layer candidates listed at the last rebuild.
        let layer_list = dev.create_buffer(&wgpu::BufferDescriptor { label: Some("layer lists"), size: particles * LAYER_LIST_WORDS as u64 * 4, usage: store, mapped_at_creation: false });
        // Per queue, particles queued and the queue's length; the dispatch sizes of the gather
        // and of `effector` (sim_layers.wgsl).
        let layer_info = init("queue info", bytemuck::cast_slice(&[0u32; 4]), store);
        let gather_size = init("gather and effector sizes", bytemuck::cast_slice(&[0u32; 6]), store | wgpu::BufferUsages::INDIRECT);
        let gather_size_bg = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("dispatch sizes bind group"),
            layout: &self.layers.size_layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: gather_size.as_entire_binding() }],
        });
        // The cloths not yet done, packed, rewritten before each submission: every kernel runs over
        // these only, so finished cloths cost nothing while the slowest settle.
        let all: Vec<u32> = (0..n as u32).collect();
        let running_buf = init("running cloths", bytemuck::cast_slice(&all), wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST);
        let uniform = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("step uniforms"),
            size: self.uniform_stride * (SUBMIT_STEPS as u64 + 1),
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        // Ping-pong: parity k reads positions k and writes positions 1 − k.
        let grid_bg: Vec<wgpu::BindGroup> = (0..2).map(|k| bind(dev, "grid bind group", &self.grid.layout, &[&uniform], &[&state, &pos[k], &grid_count, &grid_slot, &grid_span, &running_buf, &grid_overflow])).collect();
        let solve_u = init(
            "solve uniform",
            bytemuck::bytes_of(&SolveUniform { passes: self.pass_count, iterations: cfg.iterations, relax_iterations: cfg.relax_iterations, _pad1: 0 }),
            wgpu::BufferUsages::UNIFORM,
        );
        let solve_bg: Vec<wgpu::BindGroup> = (0..2)
            .map(|k| {
                let storage = [&params_buf, &state, &pos[k], &vel, &pred, &pos[1 - k], &self.edges, &self.passes, &running_buf, &start_pos, &layer_out, &motion, &layer_queue, &layer_info, &slack];
                bind(dev, "solve bind group", &self.solve.layout, &[&uniform, &solve_u], &storage)
            })
            .collect();
        let layer_bg: Vec<wgpu::BindGroup> = (0..2)
            .map(|k| {
                let storage = [&params_buf, &state, &pos[k], &pred, &grid_count, &grid_slot, &grid_span, &running_buf, &layer_out, &layer_queue, &layer_info, &layer_list, &grid_overflow];
                bind(dev, "layer bind group", &self.layers.layout, &[&uniform], &storage)
            })
            .collect();
        let check_bg: Vec<wgpu::BindGroup> =
            (0..2).map(|k| bind(dev, "check bind group", &self.check.layout, &[&uniform], &[&params_buf, &state, &pos[k], &vel, &grid_overflow, &anchor, &running_buf])).collect();

        let max_steps = cfg.max_substeps(params).min(limit.unwrap_or(u32::MAX));
        let state_bytes = (n * std::mem::size_of::<InstanceState>()) as u64;
        let state_staging = ctx.staging_buffer(state_bytes);
        let mut data = vec![0u8; uniform.size() as usize];
        let mut step = 0u32;
        let mut running = all;
        while step < max_steps {
            let t_record = std::time::Instant::now();
            let count = SUBMIT_STEPS.min(max_steps - step);
            let na = running.len() as u32;
            for j in 0..=count {
                let u = StepUniform { step: step + j, dt: cfg.dt, running: na, collide: cfg.collides(step + j) as u32 };
                let at = (j as u64 * self.uniform_stride) as usize;
                data[at..at + 16].copy_from_slice(bytemuck::bytes_of(&u));
            }
            ctx.queue.write_buffer(&uniform, 0, &data);
            ctx.queue.write_buffer(&running_buf, 0, bytemuck::cast_slice(&running));
            let particle_groups = (na * PARTICLES).div_ceil(WORKGROUP);
            let constraint_groups = self.kernel.workgroups(na);
            let cloth_groups = na.div_ceil(CLOTHS_PER_GROUP);
            let cell_groups = (na * HASH_CELLS as u32).div_ceil(WORKGROUP);
            let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("substeps") });
            {
                let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("substeps"), timestamp_writes: None });
                // Group 1 is written by `schedule` and `schedule_effector` alone; the other
                // pipelines leave it unused.
                pass.set_bind_group(1, &gather_size_bg, &[]);
                if step == 0 {
                    // Every edge's compression slack, from the start positions, once (the first
                    // submission's uniform 0 lists every cloth).
                    pass.set_bind_group(0, &solve_bg[0], &[0]);
                    pass.set_pipeline(&self.solve.slack);
                    pass.dispatch_workgroups(cloth_groups, 1, 1);
                }
                for j in 0..count {
                    let s = step + j;
                    let parity = (s % 2) as usize;
                    let off = [(j as u64 * self.uniform_stride) as u32];
                    // The grid, and with it the gather's queue, is kept between rebuilds.
                    let rebuild = cfg.rebuilds_grid(s);
                    if rebuild {
                        pass.set_bind_group(0, &grid_bg[parity], &off);
                        pass.set_pipeline(&self.grid.clear);
                        pass.dispatch_workgroups(cell_groups, 1, 1);
                        pass.set_pipeline(&self.grid.insert);
                        pass.dispatch_workgroups(particle_groups, 1, 1);
                    }
                    pass.set_bind_group(0, &solve_bg[parity], &off);
                    pass.set_pipeline(&self.solve.motion);
                    pass.dispatch_workgroups(cloth_groups, 1, 1);
                    pass.set_pipeline(&self.solve.constraints);
                    pass.dispatch_workgroups(constraint_groups, 1, 1);
                    if cfg.collides(s) {
                        pass.set_bind_group(0, &layer_bg[parity], &off);
                        if rebuild {
                            pass.set_pipeline(&self.layers.mark);
                            pass.dispatch_workgroups(particle_groups, 1, 1);
                            pass.set_pipeline(&self.layers.schedule);
                            pass.dispatch_workgroups(1, 1, 1);
                        }
                        // A rebuild also lists each queued particle's layer candidates.
                        pass.set_pipeline(if rebuild { &self.layers.gather_build } else { &self.layers.gather });
                        pass.dispatch_workgroups_indirect(&gather_size, 0);
                        pass.set_bind_group(0, &solve_bg[parity], &off);
                    }
                    pass.set_pipeline(&self.solve.collide);
                    pass.dispatch_workgroups(particle_groups, 1, 1);
                    // The particles `collide` queued near the effector.
                    pass.set_bind_group(0, &layer_bg[parity], &off);
                    pass.set_pipeline(&self.layers.schedule_effector);
                    pass.dispatch_workgroups(1, 1, 1);
                    pass.set_bind_group(0, &solve_bg[parity], &off);
                    pass.set_pipeline(&self.solve.effector);
                    pass.dispatch_workgroups_indirect(&gather_size, 12);
                    if (s + 1).is_multiple_of(cfg.check_interval) {
                        let off_after = [((j + 1) as u64 * self.uniform_stride) as u32];
                        pass.set_pipeline(&self.check.pipeline);
                        pass.set_bind_group(0, &check_bg[1 - parity], &off_after);
                        pass.dispatch_workgroups(na, 1, 1);
                    }
                }
            }
            let recorded = t_record.elapsed();
            ctx.queue.submit([enc.finish()]);
            step += count;
            progress(step);
            let bytes = ctx.read_buffer_via(&state, &state_staging, state_bytes)?;
            log::debug!("substeps {}..{step}: {na} running, recorded in {:.1} ms, ran in {:.1} ms", step - count, recorded.as_secs_f64() * 1e3, (t_record.elapsed() - recorded).as_secs_f64() * 1e3);
            let states: &[InstanceState] = bytemuck::cast_slice(&bytes);
            // Retire the cloths that finished: after this they are never dispatched, so both
            // position buffers must hold their final positions (the ping-pong stops for them).
            let (finished, still): (Vec<u32>, Vec<u32>) = running.iter().partition(|&&k| states[k as usize].done != 0);
            if !finished.is_empty() {
                let (latest, other) = (&pos[(step % 2) as usize], &pos[1 - (step % 2) as usize]);
                let cloth_bytes = PARTICLES as u64 * VEC4;
                let mut enc = dev.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("retire cloths") });
                if cfg.relax_iterations > 0 {
                    // Relax the stretch they were left with, in their latest positions (the bind
                    // group of the other parity writes those), over the finished ones only: the
                    // list and the uniform are rewritten before the next submission anyway.
                    let u = StepUniform { step, dt: cfg.dt, running: finished.len() as u32, collide: 0 };
                    ctx.queue.write_buffer(&uniform, 0, bytemuck::bytes_of(&u));
                    ctx.queue.write_buffer(&running_buf, 0, bytemuck::cast_slice(&finished));
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("stretch relaxation"), timestamp_writes: None });
                    pass.set_pipeline(&self.solve.relax);
                    pass.set_bind_group(0, &solve_bg[1 - (step % 2) as usize], &[0]);
                    pass.dispatch_workgroups((finished.len() as u32).div_ceil(CLOTHS_PER_GROUP), 1, 1);
                }
                for k in finished {
                    enc.copy_buffer_to_buffer(latest, k as u64 * cloth_bytes, other, k as u64 * cloth_bytes, cloth_bytes);
                }
                ctx.queue.submit([enc.finish()]);
            }
            running = still;
            if running.is_empty() {
                break;
            }
        }
        Ok(SimChunk { instances: n, substeps: step, pos, vel, state, _pred: pred, _anchor: anchor, _params: params_buf, _grid_count: grid_count, _grid_slot: grid_slot, _grid_span: grid_span, _grid_overflow: grid_overflow, _layers: [layer_out, layer_queue, layer_info, gather_size, layer_list], _motion: motion, _slack: slack })
    }
}
