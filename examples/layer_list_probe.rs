//! How many layer candidates a particle lists at a grid rebuild (cpu.rs::layer_candidates, before
//! the capacity cut), over every rebuild of the first COUNT pushes of seed 1 on the CPU reference:
//! what sizes cloth::LAYER_LIST_CAPACITY. `cargo run --release --example layer_list_probe -- [COUNT]`.
use cloth_gpu::cloth::PARTICLES;
use cloth_gpu::sim::{cpu, SimConfig};
fn main() {
    let n: u64 = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(20);
    let cfg = SimConfig::default();
    let mut hist = vec![0u64; 80];
    let mut worst = 0;
    for idx in 0..n {
        let (_, params) = cfg.reference_batch(1, idx..idx + 1);
        let mut b = cpu::CpuBatch::new(params.clone());
        let mut inst_max = 0;
        b.run_to_end_watching(&cfg, 2000, &mut |b| {
            if !cfg.rebuilds_grid(b.step) {
                return;
            }
            let x = &b.positions;
            let cells: Vec<(i32, i32)> = x.iter().map(|p| cpu::hash_cell(glam::Vec3::new(p[0], p[1], p[2]))).collect();
            for p in 0..PARTICLES {
                let c = cpu::layer_candidates(x, &cells, p).len();
                if c > 0 {
                    hist[c.min(79)] += 1;
                }
                inst_max = inst_max.max(c);
            }
        });
        worst = worst.max(inst_max);
        println!("#{idx}: max {inst_max}");
    }
    let tot: u64 = hist.iter().sum();
    println!("worst {worst}; nonzero lists {tot}; histogram {hist:?}");
}
