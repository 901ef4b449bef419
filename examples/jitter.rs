//! Where a cloth still moves at the end of the settle phase (CPU reference): the fastest particles.
use cloth_gpu::cloth::GRID_N;
use cloth_gpu::sim::{cpu, SimConfig};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let idx: u64 = a[1].parse().unwrap();
    let mut cfg = SimConfig::default();
    let (_, params) = cfg.reference_batch(1, idx..idx + 1);
    let out = cpu::run(&cfg, &params, None).unwrap();
    if let Some(path) = a.get(2) {
        cfg = toml::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    }
    let params: Vec<_> = cfg.reference_batch(1, idx..idx + 1).1;
    let mut b = cpu::CpuBatch::with_positions(params, out.positions.clone());
    b.velocities = vec![[0.0; 4]; out.positions.len()];
    // Continue from the end at rest: which particles start moving again, and how fast?
    b.step = out.substeps;
    for s in 0..40 {
        b.substep(&cfg, false, cfg.collides(b.step));
        if s % 10 == 9 {
            let mut v: Vec<(f32, usize)> = b.velocities.iter().enumerate().map(|(k, v)| ((v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt(), k)).collect();
            v.sort_by(|a, b| b.0.partial_cmp(&a.0).unwrap());
            let top: Vec<String> = v.iter().take(6).map(|(s, k)| format!("#{k}({},{}) {:.3} z={:.1}mm", k % GRID_N as usize, k / GRID_N as usize, s, b.positions[*k][2] * 1e3)).collect();
            println!("after {} substeps from rest: {}", s + 1, top.join("  "));
        }
    }
}
