//! The self-collision hash grid (`grid.wgsl`): `clear` empties it, `insert` files each running
//! cloth's particles into their cells.

use super::bindings::{self, binding, Access::*, Binding};
use super::kernel;

/// The grid layout's bindings, in binding order.
pub const BINDINGS: [Binding; 9] = [
    binding("step_u", "StepUniform", DynamicUniform),
    binding("state", "array<InstanceState>", Read),
    // Each cloth's hash cell side.
    binding("params", "array<InstanceParams>", Read),
    binding("pos", "array<vec4<f32>>", Read),
    binding("grid_count", "array<atomic<u32>>", ReadWrite),
    binding("grid_slot", "array<u32>", ReadWrite),
    // Per cell, the rows (bit j) and the columns (bit i) of the grid particles in it: lets a
    // particle whose neighbourhood holds only its own grid neighbours skip the layer gather.
    binding("grid_span", "array<atomic<u32>>", ReadWrite),
    // The cloths still running, packed: done cloths cost no invocations.
    binding("running", "array<u32>", Read),
    // Per cloth, 1 once a cell of one of its grids had more particles than slots (read by the
    // check: every grid is checked, not only those a check happens to see).
    binding("grid_overflow", "array<u32>", ReadWrite),
];

// Within what `GpuContext::new` asks of a device.
const _: () = assert!(bindings::storage_count(&BINDINGS) <= crate::infra::gpu_context::STORAGE_BUFFERS_PER_STAGE);

pub struct GridPipeline {
    pub layout: wgpu::BindGroupLayout,
    pub clear: wgpu::ComputePipeline,
    pub insert: wgpu::ComputePipeline,
}

impl GridPipeline {
    pub fn new(device: &wgpu::Device) -> Self {
        let layout = bindings::layout(device, "grid layout", &BINDINGS);
        let m = kernel::module(device, "grid.wgsl", &[(0, &BINDINGS)], include_str!("grid.wgsl"));
        Self {
            clear: kernel::pipeline(device, "grid clear", &[&layout], &m, "clear"),
            insert: kernel::pipeline(device, "grid insert", &[&layout], &m, "insert"),
            layout,
        }
    }
}
