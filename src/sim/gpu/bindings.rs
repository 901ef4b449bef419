//! One declaration per binding: a kernel module's table of [`Binding`]s makes both the bind group
//! layout's entries (Rust) and the `@group(g) @binding(k) var ...;` lines its shader is prefixed
//! with (WGSL), and bind groups are filled by name, so the three cannot disagree.

/// How a kernel reads a binding.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Access {
    /// A 16-byte uniform at a fixed offset.
    Uniform,
    /// A 16-byte uniform read through a dynamic offset (the step's).
    DynamicUniform,
    /// A storage buffer read only.
    Read,
    /// A storage buffer written.
    ReadWrite,
}

/// One binding of a bind group, at its index in its table.
#[derive(Clone, Copy, Debug)]
pub struct Binding {
    /// Its WGSL name, and the name the bind group is filled by.
    pub name: &'static str,
    /// Its WGSL type, e.g. `array<vec4<f32>>`.
    pub ty: &'static str,
    pub access: Access,
}

pub const fn binding(name: &'static str, ty: &'static str, access: Access) -> Binding {
    Binding { name, ty, access }
}

/// Size of every uniform the simulator binds, bytes.
pub const UNIFORM_SIZE: u64 = 16;

/// Storage buffers in a table (what a device's per-stage limit counts).
pub const fn storage_count(table: &[Binding]) -> u32 {
    let mut n = 0;
    let mut k = 0;
    while k < table.len() {
        if matches!(table[k].access, Access::Read | Access::ReadWrite) {
            n += 1;
        }
        k += 1;
    }
    n
}

/// The WGSL declarations of `table` as bind group `group`.
pub fn wgsl(group: u32, table: &[Binding]) -> String {
    table
        .iter()
        .enumerate()
        .map(|(k, b)| {
            let space = match b.access {
                Access::Uniform | Access::DynamicUniform => "uniform",
                Access::Read => "storage, read",
                Access::ReadWrite => "storage, read_write",
            };
            format!("@group({group}) @binding({k}) var<{space}> {}: {};\n", b.name, b.ty)
        })
        .collect()
}

/// The bind group layout of `table`, for compute kernels.
pub fn layout(device: &wgpu::Device, label: &str, table: &[Binding]) -> wgpu::BindGroupLayout {
    let entries: Vec<wgpu::BindGroupLayoutEntry> = table
        .iter()
        .enumerate()
        .map(|(k, b)| {
            let ty = match b.access {
                Access::Uniform => wgpu::BufferBindingType::Uniform,
                Access::DynamicUniform => wgpu::BufferBindingType::Uniform,
                Access::Read => wgpu::BufferBindingType::Storage { read_only: true },
                Access::ReadWrite => wgpu::BufferBindingType::Storage { read_only: false },
            };
            let uniform = matches!(b.access, Access::Uniform | Access::DynamicUniform);
            wgpu::BindGroupLayoutEntry {
                binding: k as u32,
                visibility: wgpu::ShaderStages::COMPUTE,
                ty: wgpu::BindingType::Buffer {
                    ty,
                    has_dynamic_offset: b.access == Access::DynamicUniform,
                    min_binding_size: if uniform { wgpu::BufferSize::new(UNIFORM_SIZE) } else { None },
                },
                count: None,
            }
        })
        .collect();
    device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor { label: Some(label), entries: &entries })
}

/// A bind group of `table`, each binding filled with the buffer `buffer(name)` gives.
pub fn bind<'b>(
    device: &wgpu::Device,
    label: &str,
    layout: &wgpu::BindGroupLayout,
    table: &[Binding],
    buffer: impl Fn(&str) -> &'b wgpu::Buffer,
) -> wgpu::BindGroup {
    let entries: Vec<wgpu::BindGroupEntry> = table
        .iter()
        .enumerate()
        .map(|(k, b)| {
            let buf = buffer(b.name);
            let resource = match b.access {
                Access::Uniform | Access::DynamicUniform => wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: buf,
                    offset: 0,
                    size: wgpu::BufferSize::new(UNIFORM_SIZE),
                }),
                Access::Read | Access::ReadWrite => buf.as_entire_binding(),
            };
            wgpu::BindGroupEntry { binding: k as u32, resource }
        })
        .collect();
    device.create_bind_group(&wgpu::BindGroupDescriptor { label: Some(label), layout, entries: &entries })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn declarations_follow_the_table() {
        let t = [
            binding("step_u", "StepUniform", Access::DynamicUniform),
            binding("pos", "array<vec4<f32>>", Access::Read),
            binding("out", "array<u32>", Access::ReadWrite),
        ];
        assert_eq!(
            wgsl(1, &t),
            "@group(1) @binding(0) var<uniform> step_u: StepUniform;\n@group(1) @binding(1) var<storage, read> pos: array<vec4<f32>>;\n@group(1) @binding(2) var<storage, read_write> out: array<u32>;\n"
        );
        assert_eq!(storage_count(&t), 2);
    }
}
