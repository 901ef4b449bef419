//! Where the effector contact goes wrong, on the CPU reference: every 10 substeps of one instance,
//! the particle deepest inside the effector sphere and the most stretched structural edge, with
//! where they are relative to the effector's centre, and how many edge/triangle pairs of the
//! mesh cross (when crossing layers appear).
//! `[SEED=S] cargo run --release --example grip_probe -- INDEX [CONFIG.toml]` (seed 1).
use cloth_gpu::cloth::{mesh, CELL, EFFECTOR_RADIUS, GRID_N, PARTICLES};
use cloth_gpu::sim::{cpu, scenario, SimConfig};
use glam::Vec3;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let idx: u64 = a.get(1).map(|s| s.parse().unwrap()).unwrap_or(3);
    let cfg: SimConfig = cloth_gpu::config::Config::load(a.get(2).map(std::path::Path::new)).unwrap().sim;
    let seed: u64 = std::env::var("SEED").map(|s| s.parse().unwrap()).unwrap_or(1);
    let (push, params) = cfg.reference_batch(seed, idx..idx + 1);
    println!("{:?}", push[0]);
    let prm = params[0];
    let s0 = scenario::settle_step(&prm, cfg.dt);
    let v3 = |p: [f32; 4]| Vec3::new(p[0], p[1], p[2]);
    let mut b = cpu::CpuBatch::new(params.clone());
    let max = cfg.max_substeps(&params);
    b.run_to_end_watching(&cfg, max, &mut |b| {
        if b.step % 10 != 0 {
            return;
        }
        let (c, active) = cpu::effector_at(&prm, scenario::step_time(&prm, s0, b.step, cfg.dt));
        let x = &b.positions;
        let crossing = mesh::self_intersections(x);
        if !active {
            println!("step {:4} effector lifted | crossing pairs {crossing}", b.step);
            return;
        }
        let mut deep = (f32::MIN, 0u32);
        for p in 0..PARTICLES {
            let d = EFFECTOR_RADIUS + prm.thickness - (v3(x[p as usize]) - c).length();
            if d > deep.0 {
                deep = (d, p);
            }
        }
        let mut worst = (0.0f32, 0u32, 0u32);
        for p in 0..PARTICLES {
            for q in [p + 1, p + GRID_N] {
                if q < PARTICLES && (q != p + 1 || p % GRID_N + 1 < GRID_N) {
                    let s = (v3(x[p as usize]) - v3(x[q as usize])).length() / CELL - 1.0;
                    if s > worst.0 {
                        worst = (s, p, q);
                    }
                }
            }
        }
        let rel = |p: u32| (v3(x[p as usize]) - c) * 1e3;
        let ij = |p: u32| (p % GRID_N, p / GRID_N);
        println!(
            "step {:4} c z {:.2} mm | deepest {:?} {:.2} mm at {:.1?} | worst edge {:?}-{:?} {:.0}% at {:.1?} / {:.1?} | crossing pairs {crossing}",
            b.step, c.z * 1e3, ij(deep.1), deep.0 * 1e3, rel(deep.1), ij(worst.1), ij(worst.2), worst.0 * 100.0, rel(worst.1), rel(worst.2)
        );
    });
}
