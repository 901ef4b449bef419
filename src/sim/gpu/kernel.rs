//! What every simulation kernel module shares: the WGSL prelude (constants and structs emitted
//! from Rust, `common.wgsl`, the module's bindings) and pipeline creation.

use super::bindings::{self, Binding};
use super::{CLOTHS_PER_GROUP, WORKGROUP};
use crate::cloth;
use crate::sim::layout::{InstanceParams, InstanceState, PassUniform, SolveUniform, StepMotion, StepUniform};

/// Full WGSL source of a simulation shader: shared constants and structs, common functions, the
/// bind groups `groups` (group index, table), then `body`.
pub fn shader_source(groups: &[(u32, &[Binding])], body: &str) -> String {
    let decls: String = groups.iter().map(|(g, t)| bindings::wgsl(*g, t)).collect();
    format!(
        "const CLOTHS_PER_GROUP: u32 = {CLOTHS_PER_GROUP}u;\n{}{}const PARTICLE_THREADS: u32 = {WORKGROUP}u;\n{}\n{}\n{}\n{}\n{}\n{}\n{}\n{decls}\n{body}",
        cloth::wgsl_constants(),
        crate::sim::model::wgsl_constants(),
        InstanceParams::wgsl(),
        InstanceState::wgsl(),
        StepMotion::wgsl(),
        StepUniform::wgsl(),
        SolveUniform::wgsl(),
        PassUniform::wgsl(),
        include_str!("common.wgsl"),
    )
}

pub fn module(device: &wgpu::Device, label: &str, groups: &[(u32, &[Binding])], body: &str) -> wgpu::ShaderModule {
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(shader_source(groups, body).into()),
    })
}

/// A compute pipeline for `entry`, reading the bind groups `layouts` (in group order).
pub fn pipeline(
    device: &wgpu::Device,
    label: &str,
    layouts: &[&wgpu::BindGroupLayout],
    module: &wgpu::ShaderModule,
    entry: &str,
) -> wgpu::ComputePipeline {
    let groups: Vec<Option<&wgpu::BindGroupLayout>> = layouts.iter().map(|l| Some(*l)).collect();
    let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
        label: Some(label),
        bind_group_layouts: &groups,
        immediate_size: 0,
    });
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(label),
        layout: Some(&pl),
        module,
        entry_point: Some(entry),
        compilation_options: Default::default(),
        cache: None,
    })
}
