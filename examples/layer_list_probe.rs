//! How many layer candidates a particle lists at a grid rebuild (cpu.rs::layer_candidates, before
//! the capacity cut), over every rebuild of the first COUNT pushes of seed 1 on the CPU reference:
//! what sizes cloth::LAYER_LIST_CAPACITY. `cargo run --release --example layer_list_probe -- [COUNT]`.
use cloth_gpu::cloth::{GRID_N, PARTICLES, HASH_CELL};
use cloth_gpu::sim::{cpu, SimConfig};
fn main() {
    let n: u64 = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(20);
    let r = HASH_CELL;
    let cfg = SimConfig::default();
    let mut hist = vec![0u64; 80];
    let mut worst = 0;
    for idx in 0..n {
        let (_, params) = cfg.reference_batch(1, idx..idx + 1);
        let mut b = cpu::CpuBatch::new(params.clone());
        let mut inst_max = 0;
        b.run_to_end_watching(&cfg, 2000, &mut |b| {
            if !cfg.rebuilds_grid(b.step) { return; }
            let x = &b.positions;
            for p in 0..PARTICLES {
                let (i, j) = ((p % GRID_N) as i32, (p / GRID_N) as i32);
                let mut c = 0;
                for o in 0..PARTICLES {
                    let (oi, oj) = ((o % GRID_N) as i32, (o / GRID_N) as i32);
                    if (oi - i).abs() <= cpu::SELF_EXCLUDE && (oj - j).abs() <= cpu::SELF_EXCLUDE { continue; }
                    let (a, bb) = (x[p as usize], x[o as usize]);
                    let d2 = (a[0]-bb[0]).powi(2) + (a[1]-bb[1]).powi(2);
                    if d2 < r * r { c += 1; }
                }
                if c > 0 { hist[c.min(79)] += 1; }
                inst_max = inst_max.max(c);
            }
        });
        worst = worst.max(inst_max);
        println!("#{idx}: max {inst_max}");
    }
    let tot: u64 = hist.iter().sum();
    println!("worst {worst}; nonzero lists {tot}; histogram {:?}", hist);
}
