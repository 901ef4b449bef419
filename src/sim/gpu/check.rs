//! The speed and health check and the settle decision (`check.wgsl`), one workgroup per cloth
//! every `check_interval` substeps; mirrors `cpu::check_stats` and `cpu::apply_check`.

use super::bindings::{self, binding, Access::*, Binding};
use super::kernel;

/// The check layout's bindings, in binding order.
pub const BINDINGS: [Binding; 8] = [
    binding("step_u", "StepUniform", DynamicUniform),
    binding("params", "array<InstanceParams>", Read),
    binding("state", "array<InstanceState>", ReadWrite),
    binding("pos", "array<vec4<f32>>", Read),
    binding("vel", "array<vec4<f32>>", Read),
    // Per cloth, 1 once a hash cell or a layer list overflowed (grid `insert`, layers
    // `gather_build`).
    binding("grid_overflow", "array<u32>", Read),
    // Positions at the previous check: the settle test measures displacement since then.
    binding("anchor", "array<vec4<f32>>", ReadWrite),
    // The cloths still running, packed.
    binding("running", "array<u32>", Read),
];

// Within what `GpuContext::new` asks of a device.
const _: () = assert!(bindings::storage_count(&BINDINGS) <= crate::infra::gpu_context::STORAGE_BUFFERS_PER_STAGE);

pub struct CheckPipeline {
    pub layout: wgpu::BindGroupLayout,
    pub pipeline: wgpu::ComputePipeline,
}

impl CheckPipeline {
    pub fn new(device: &wgpu::Device) -> Self {
        let layout = bindings::layout(device, "check layout", &BINDINGS);
        let m = kernel::module(device, "check.wgsl", &[(0, &BINDINGS)], include_str!("check.wgsl"));
        Self { pipeline: kernel::pipeline(device, "check", &[&layout], &m, "check"), layout }
    }
}
