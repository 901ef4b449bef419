//! Layer separation on the particles that need it (`layers.wgsl`): `mark` queues them, `schedule`
//! writes the indirect dispatch size, `gather_build` lists each queued particle's layer candidates
//! and gathers over them at a grid rebuild, `gather` over the kept lists on the other layer
//! passes; `schedule_effector` sizes the solve pipeline's `effector` dispatch. Mirrors
//! `cpu::layer_candidates` and `cpu::layer_intrusion`.

use super::bindings::{self, binding, Access::*, Binding};
use super::kernel;

/// The layer layout's bindings (group 0), in binding order.
pub const BINDINGS: [Binding; 14] = [
    binding("step_u", "StepUniform", DynamicUniform),
    binding("params", "array<InstanceParams>", Read),
    binding("state", "array<InstanceState>", Read),
    binding("pos_in", "array<vec4<f32>>", Read),
    binding("pred", "array<vec4<f32>>", Read),
    binding("grid_count", "array<u32>", Read),
    binding("grid_slot", "array<u32>", Read),
    binding("grid_span", "array<u32>", Read),
    // The cloths still running, packed.
    binding("running", "array<u32>", Read),
    // Per particle: the surface normal in xyz and the separation along it in w, m; all zero
    // where no gather ran (read by the solve pipeline's `collide` and `effector`).
    binding("layer_out", "array<vec4<f32>>", ReadWrite),
    // Two queues of global particle indices: the gather's in the first half, and in the second
    // the particles `collide` queues near the effector for `effector` (`effector_queue()`).
    binding("queue", "array<u32>", ReadWrite),
    // [0]: particles queued for the gather so far; [1]: the gather queue's length for the
    // dispatch `schedule` sized; [2] and [3]: the same for the effector queue.
    binding("queue_info", "array<atomic<u32>>", ReadWrite),
    // Per gather queue slot, the layer candidates `gather_build` listed (LAYER_LIST_WORDS words:
    // the count, then the particle indices, two to a word).
    binding("layer_list", "array<u32>", ReadWrite),
    // Per cloth, 1 once a hash cell or a layer list had more particles than room.
    binding("grid_overflow", "array<u32>", ReadWrite),
];

/// The schedules' second group: the indirect dispatch sizes in workgroups x, y, z, the gather's
/// in 0..3 and `effector`'s in 3..6. Bound for the schedules only, as a buffer cannot be storage
/// and indirect in one dispatch.
pub const SIZE_BINDINGS: [Binding; 1] = [binding("gather_size", "array<u32, 6>", ReadWrite)];

/// Byte offsets of the two indirect dispatch sizes in the `gather_size` buffer.
pub const GATHER_SIZE_OFFSET: u64 = 0;
pub const EFFECTOR_SIZE_OFFSET: u64 = 12;

// Within what `GpuContext::new` asks of a device.
const _: () = assert!(
    bindings::storage_count(&BINDINGS) + bindings::storage_count(&SIZE_BINDINGS)
        <= crate::infra::gpu_context::STORAGE_BUFFERS_PER_STAGE
);

pub struct LayerPipeline {
    pub layout: wgpu::BindGroupLayout,
    pub size_layout: wgpu::BindGroupLayout,
    pub mark: wgpu::ComputePipeline,
    pub schedule: wgpu::ComputePipeline,
    pub schedule_effector: wgpu::ComputePipeline,
    pub gather_build: wgpu::ComputePipeline,
    pub gather: wgpu::ComputePipeline,
}

impl LayerPipeline {
    pub fn new(device: &wgpu::Device) -> Self {
        let layout = bindings::layout(device, "layer layout", &BINDINGS);
        let size_layout = bindings::layout(device, "dispatch sizes layout", &SIZE_BINDINGS);
        let m =
            kernel::module(device, "layers.wgsl", &[(0, &BINDINGS), (1, &SIZE_BINDINGS)], include_str!("layers.wgsl"));
        Self {
            mark: kernel::pipeline(device, "layer mark", &[&layout], &m, "mark"),
            schedule: kernel::pipeline(device, "layer schedule", &[&layout, &size_layout], &m, "schedule"),
            schedule_effector: kernel::pipeline(
                device,
                "effector schedule",
                &[&layout, &size_layout],
                &m,
                "schedule_effector",
            ),
            gather_build: kernel::pipeline(device, "layer gather and lists", &[&layout], &m, "gather_build"),
            gather: kernel::pipeline(device, "layer gather", &[&layout], &m, "gather"),
            layout,
            size_layout,
        }
    }
}
