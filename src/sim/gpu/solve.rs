//! One XPBD substep's own kernels (`solve.wgsl`, `contacts.wgsl`, one module and one layout): each
//! cloth's effector and clock (`step_motion`), predict and the constraint passes (the kernel
//! [`ConstraintKernel`] names), then contacts (`collide`, one thread per particle, and `effector`,
//! one per particle `collide` queued near the effector); also each edge's compression slack once
//! per run (`edge_slack`) and the stretch relaxation of cloths that are done (`relax`).

use super::bindings::{self, binding, Access::*, Binding};
use super::{kernel, CLOTHS_PER_GROUP};
use crate::infra::gpu_context::GpuContext;

/// The solve layout's bindings, in binding order.
pub const BINDINGS: [Binding; 17] = [
    binding("step_u", "StepUniform", DynamicUniform),
    binding("solve_u", "SolveUniform", Uniform),
    binding("params", "array<InstanceParams>", Read),
    binding("state", "array<InstanceState>", Read),
    binding("pos_in", "array<vec4<f32>>", Read),
    binding("vel", "array<vec4<f32>>", ReadWrite),
    binding("pred", "array<vec4<f32>>", ReadWrite),
    binding("pos_out", "array<vec4<f32>>", ReadWrite),
    binding("edges", "array<vec2<u32>>", Read),
    // The constraint passes, in solve order.
    binding("passes", "array<PassUniform>", Read),
    // The cloths still running, packed.
    binding("running", "array<u32>", Read),
    // Positions at the start of the motion: compression is resisted only below the lengths they
    // give (`edge_slack`).
    binding("start_pos", "array<vec4<f32>>", Read),
    // The layer gather's result per particle (layers.wgsl).
    binding("layer_out", "array<vec4<f32>>", Read),
    // Each cloth's effector and clock for this substep (`step_motion`).
    binding("motion", "array<StepMotion>", ReadWrite),
    // The particles near the effector, queued by `collide` for `effector` in the second half
    // (`effector_queue`; the first is the layer gather's), their count in [2] and the dispatched
    // length in [3] (layers.wgsl's `schedule_effector` sizes the dispatch).
    binding("queue", "array<u32>", ReadWrite),
    binding("queue_info", "array<atomic<u32>>", ReadWrite),
    // Per cloth and edge (`edges` order), the length below which a stretch or shear edge resists
    // compression: its length at the start of the motion, or its rest length if shorter.
    binding("slack", "array<f32>", ReadWrite),
];

// The most storage buffers one simulation kernel binds (the others bind fewer): what
// `GpuContext::new` asks of a device.
const _: () = assert!(bindings::storage_count(&BINDINGS) == crate::infra::gpu_context::STORAGE_BUFFERS_PER_STAGE);

/// How the constraint passes are parallelised. Both give bit-identical results (the edges of a
/// pass share no particle, so their order within a pass changes nothing).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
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
    pub fn workgroups(self, instances: u32) -> u32 {
        match self {
            Self::Workgroup => instances,
            Self::PerCloth => instances.div_ceil(CLOTHS_PER_GROUP),
        }
    }
}

pub struct SolvePipeline {
    pub layout: wgpu::BindGroupLayout,
    pub motion: wgpu::ComputePipeline,
    pub constraints: wgpu::ComputePipeline,
    pub collide: wgpu::ComputePipeline,
    pub effector: wgpu::ComputePipeline,
    pub relax: wgpu::ComputePipeline,
    pub slack: wgpu::ComputePipeline,
}

impl SolvePipeline {
    pub fn new(device: &wgpu::Device, kernel: ConstraintKernel) -> Self {
        let layout = bindings::layout(device, "solve layout", &BINDINGS);
        let body = format!("{}\n{}", include_str!("solve.wgsl"), include_str!("contacts.wgsl"));
        let m = kernel::module(device, "solve.wgsl", &[(0, &BINDINGS)], &body);
        let p = |label: &str, entry: &str| kernel::pipeline(device, label, &[&layout], &m, entry);
        Self {
            constraints: p(kernel.entry_point(), kernel.entry_point()),
            motion: p("step motion", "step_motion"),
            collide: p("collide", "collide"),
            effector: p("effector contact", "effector"),
            relax: p("stretch relaxation", "relax"),
            slack: p("edge slack", "edge_slack"),
            layout,
        }
    }
}
