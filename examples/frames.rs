//! Writes OBJ frames of one instance every K substeps (CPU reference):
//! `cargo run --release --example frames -- INDEX EVERY OUTDIR`.
use cloth_gpu::cloth::mesh;
use cloth_gpu::sim::{cpu, SimConfig};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let idx: u64 = a[1].parse().unwrap();
    let every: u32 = a[2].parse().unwrap();
    let dir = std::path::PathBuf::from(&a[3]);
    std::fs::create_dir_all(&dir).unwrap();
    let cfg: SimConfig = a.get(4).map(|p| toml::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()).unwrap_or_default();
    let (push, params) = cfg.reference_batch(1, idx..idx + 1);
    let mut b = cpu::CpuBatch::new(params.clone());
    b.run_to_end_watching(&cfg, cfg.max_substeps(&params), &mut |b| {
        if b.step.is_multiple_of(every) {
            let (c, _) = cpu::effector_at(&params[0], b.step as f32 * cfg.dt);
            let k = &b.positions[0];
            let vmax = b.velocities.iter().map(|v| (v[0]*v[0]+v[1]*v[1]+v[2]*v[2]).sqrt()).fold(0.0, f32::max);
            let imax = b.velocities.iter().position(|v| (v[0]*v[0]+v[1]*v[1]+v[2]*v[2]).sqrt() == vmax).unwrap();
            println!("step {:4} eff ({:6.1},{:6.1},{:4.1}) corner ({:6.1},{:6.1},{:4.1}) mm vmax {:.3} at #{} z {:.1}", b.step, c.x*1e3, c.y*1e3, c.z*1e3, k[0]*1e3, k[1]*1e3, k[2]*1e3, vmax, imax, b.positions[imax][2]*1e3);
            let text = format!("step {} eff ({:.1},{:.1},{:.1})mm strain {:.1}% speed {:.3}\n{:?}", b.step, c.x*1e3, c.y*1e3, c.z*1e3,
                100.0*mesh::max_structural_strain(&b.positions), b.states[0].max_speed, push[0]);
            mesh::write_obj(&dir.join(format!("f{:05}.obj", b.step)), &b.positions, &text).unwrap();
        }
    });
}
