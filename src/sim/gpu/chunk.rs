//! The buffers and bind groups of one chunk of instances, allocated once per `run_chunk`.

use super::{check, grid, layers, solve, Simulator, VEC4};
use crate::cloth::{self, HASH_CAPACITY, LAYER_LIST_WORDS, PARTICLES};
use crate::infra::gpu_context::GpuContext;
use crate::sim::layout::{InstanceParams, InstanceState, SolveUniform, StepMotion};
use crate::sim::{initial_positions, SimConfig};
use crate::{Error, Result};
use wgpu::util::DeviceExt;

pub(super) const HASH_CELLS: u64 = (cloth::HASH_DIM * cloth::HASH_DIM) as u64;

/// The GPU buffers of one chunk of instances, kept on the GPU after the run so later stages (the
/// renderer) can read the positions where they are.
pub struct SimChunk {
    pub instances: usize,
    /// Substeps executed.
    pub substeps: u32,
    pub(super) pos: [wgpu::Buffer; 2],
    pub(super) vel: wgpu::Buffer,
    pub(super) state: wgpu::Buffer,
    /// Every other buffer the kernels use, by binding name (kept alive with the chunk).
    pub(super) others: Vec<(&'static str, wgpu::Buffer)>,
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

    /// Reads back the whole buffer bound as `name` (a binding name of the kernels' tables, e.g.
    /// "pred" or "layer_out"; "pos" is the latest positions): what the kernels of the last
    /// substep left there, for tests and diagnostics. Buffers the host only writes (the uniforms,
    /// the running list, the start positions) cannot be read.
    pub fn read_named(&self, ctx: &GpuContext, name: &str) -> Result<Vec<u8>> {
        let b = match name {
            "pos" => Some(self.positions()),
            "vel" => Some(&self.vel),
            "state" => Some(&self.state),
            other => self.find(other),
        };
        match b {
            Some(b) if b.usage().contains(wgpu::BufferUsages::COPY_SRC) => ctx.read_buffer(b, b.size()),
            _ => Err(Error::InvalidArgument(format!("no readable chunk buffer {name:?}"))),
        }
    }

    fn find(&self, name: &str) -> Option<&wgpu::Buffer> {
        self.others.iter().find(|(n, _)| *n == name).map(|(_, b)| b)
    }

    /// The buffer bound as `name`, which the kernels' tables guarantee exists.
    pub(super) fn buffer(&self, name: &str) -> &wgpu::Buffer {
        self.find(name).unwrap_or_else(|| panic!("no chunk buffer {name:?}"))
    }
}

/// Per parity (which position buffer the substep reads), the bind group of each layout, and the
/// dispatch-size group.
pub(super) struct ChunkBindings {
    pub grid: [wgpu::BindGroup; 2],
    pub solve: [wgpu::BindGroup; 2],
    pub layers: [wgpu::BindGroup; 2],
    pub check: [wgpu::BindGroup; 2],
    pub sizes: wgpu::BindGroup,
}

/// Allocates a chunk's buffers for `params`, starting flat unless `start` gives the positions.
pub(super) fn allocate(
    sim: &Simulator,
    ctx: &GpuContext,
    cfg: &SimConfig,
    params: &[InstanceParams],
    start: Option<&[[f32; 4]]>,
) -> Result<SimChunk> {
    let n = params.len();
    let dev = &ctx.device;
    let init = |label: &str, contents: &[u8], usage: wgpu::BufferUsages| {
        dev.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage })
    };
    let store = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
    // wgpu zero-initialises every buffer made without contents.
    let zeroed = |label: &str, size: u64| {
        dev.create_buffer(&wgpu::BufferDescriptor { label: Some(label), size, usage: store, mapped_at_creation: false })
    };
    let x0: Vec<[f32; 4]> = match start {
        Some(x) if x.len() == n * PARTICLES as usize => x.to_vec(),
        Some(x) => return Err(Error::InvalidArgument(format!("{} start positions for {n} instances", x.len()))),
        None => params.iter().flat_map(initial_positions).collect(),
    };
    let v0 = vec![[0f32; 4]; x0.len()];
    let particles = n as u64 * PARTICLES as u64;
    let x0b: &[u8] = bytemuck::cast_slice(&x0);
    let pos = [init("positions A", x0b, store), init("positions B", x0b, store)];
    let vel = init("velocities", bytemuck::cast_slice(&v0), store);
    let state = init("instance state", bytemuck::cast_slice(&vec![InstanceState::default(); n]), store);
    let all: Vec<u32> = (0..n as u32).collect();
    let others = vec![
        ("pred", init("predicted positions", x0b, store)),
        ("anchor", init("settle anchors", x0b, store)),
        // Compression is measured against the cloth as the motion found it.
        ("start_pos", init("start positions", x0b, wgpu::BufferUsages::STORAGE)),
        ("params", init("instance params", bytemuck::cast_slice(params), store)),
        ("grid_count", zeroed("grid counts", n as u64 * HASH_CELLS * 4)),
        ("grid_slot", zeroed("grid slots", n as u64 * HASH_CELLS * HASH_CAPACITY as u64 * 4)),
        ("grid_span", zeroed("grid spans", n as u64 * HASH_CELLS * 8)),
        ("slack", zeroed("edge slack", n as u64 * cloth::EDGES as u64 * 4)),
        ("motion", zeroed("step motion", (n * std::mem::size_of::<StepMotion>()) as u64)),
        ("layer_out", zeroed("layer separations", particles * VEC4)),
        // Per cloth, whether a hash cell or a layer list ever overflowed.
        ("grid_overflow", zeroed("grid overflow flags", n as u64 * 4)),
        // The layer gather's queue, then the effector's: each particle at most once in each.
        ("queue", zeroed("layer and effector queues", 2 * particles * 4)),
        // Per gather queue slot, the layer candidates listed at the last rebuild.
        ("layer_list", zeroed("layer lists", particles * LAYER_LIST_WORDS as u64 * 4)),
        // Per queue, particles queued and the queue's length (layers.wgsl).
        ("queue_info", init("queue info", bytemuck::cast_slice(&[0u32; 4]), store)),
        // The dispatch sizes of the gather and of `effector`.
        (
            "gather_size",
            init("gather and effector sizes", bytemuck::cast_slice(&[0u32; 6]), store | wgpu::BufferUsages::INDIRECT),
        ),
        // The cloths not yet done, packed, rewritten before each submission: every kernel runs
        // over these only, so finished cloths cost nothing while the slowest settle.
        (
            "running",
            init(
                "running cloths",
                bytemuck::cast_slice(&all),
                wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
            ),
        ),
        (
            "step_u",
            dev.create_buffer(&wgpu::BufferDescriptor {
                label: Some("step uniforms"),
                size: sim.uniform_stride * (super::SUBMIT_STEPS as u64 + 1),
                usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            }),
        ),
        (
            "solve_u",
            init(
                "solve uniform",
                bytemuck::bytes_of(&SolveUniform {
                    passes: sim.pass_count,
                    iterations: cfg.iterations,
                    relax_iterations: cfg.relax_iterations,
                    _pad1: 0,
                }),
                wgpu::BufferUsages::UNIFORM,
            ),
        ),
    ];
    Ok(SimChunk { instances: n, substeps: 0, pos, vel, state, others })
}

/// The chunk's bind groups. Ping-pong: parity k reads positions k and writes positions 1 − k.
pub(super) fn bind(sim: &Simulator, ctx: &GpuContext, c: &SimChunk) -> ChunkBindings {
    let dev = &ctx.device;
    let group = |label: &str, layout: &wgpu::BindGroupLayout, table: &[super::bindings::Binding], k: usize| {
        super::bindings::bind(dev, label, layout, table, |name| match name {
            "pos" | "pos_in" => &c.pos[k],
            "pos_out" => &c.pos[1 - k],
            "vel" => &c.vel,
            "state" => &c.state,
            "edges" => &sim.edges,
            "passes" => &sim.passes,
            other => c.buffer(other),
        })
    };
    let both = |label: &str, layout: &wgpu::BindGroupLayout, table: &[super::bindings::Binding]| {
        [group(label, layout, table, 0), group(label, layout, table, 1)]
    };
    ChunkBindings {
        grid: both("grid bind group", &sim.grid.layout, &grid::BINDINGS),
        solve: both("solve bind group", &sim.solve.layout, &solve::BINDINGS),
        layers: both("layer bind group", &sim.layers.layout, &layers::BINDINGS),
        check: both("check bind group", &sim.check.layout, &check::BINDINGS),
        sizes: group("dispatch sizes bind group", &sim.layers.size_layout, &layers::SIZE_BINDINGS, 0),
    }
}
