use cloth_gpu::sim::{cpu, SimConfig};
use cloth_gpu::cloth::mesh;
fn main() {
    let cfg = SimConfig::default();
    let (_, mut params) = cfg.reference_batch(1, 0..1);
    params[0].start_x = 1.0; params[0].end_x = 1.0;
    let mut b = cpu::CpuBatch::new(params.clone());
    for s in 0..300u32 {
        b.substep(cfg.dt, false, cfg.collides(b.step));
        if s % 50 == 0 {
            let zmax = b.positions.iter().map(|p| p[2]).fold(0.0, f32::max);
            let vmax = b.velocities.iter().map(|v| (v[0]*v[0]+v[1]*v[1]+v[2]*v[2]).sqrt()).fold(0.0, f32::max);
            println!("step {} strain {:.4} zmax {:.5} vmax {:.4}", s, mesh::max_structural_strain(&b.positions), zmax, vmax);
        }
    }
}
