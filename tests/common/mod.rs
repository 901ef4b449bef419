//! Helpers shared by the GPU integration tests (each test runs in its own process under nextest).
#![allow(dead_code)]

use cloth_gpu::cloth::{GRID_N, PARTICLES};
use cloth_gpu::gpu::{AdapterChoice, GpuContext};
use cloth_gpu::sim::layout::InstanceParams;
use cloth_gpu::sim::SimConfig;

pub fn ctx() -> GpuContext {
    GpuContext::new(AdapterChoice::Auto).expect("a wgpu adapter (lavapipe: apt-get install mesa-vulkan-drivers)")
}

/// Params of instance `i` of seed `seed` with the effector parked far off the cloth.
pub fn idle_params(cfg: &SimConfig, seed: u64, i: u64) -> InstanceParams {
    let (_, mut p) = cfg.reference_batch(seed, i..i + 1);
    p[0].start_x = 1.0;
    p[0].end_x = 1.0;
    p[0].grip_x = 1.0;
    p[0]
}

pub fn max_abs_diff(a: &[[f32; 4]], b: &[[f32; 4]]) -> f32 {
    a.iter().zip(b).flat_map(|(p, q)| (0..3).map(move |k| (p[k] - q[k]).abs())).fold(0.0, f32::max)
}

pub fn xyz(p: [f32; 4]) -> glam::Vec3 {
    glam::Vec3::new(p[0], p[1], p[2])
}

pub fn corner(positions: &[[f32; 4]]) -> glam::Vec3 {
    xyz(positions[0])
}

/// The particle diagonally opposite the pushed corner.
pub fn far_corner(positions: &[[f32; 4]]) -> glam::Vec3 {
    xyz(positions[(PARTICLES - 1) as usize])
}

pub const N: u32 = GRID_N;
