//! Where the effector contact goes wrong, on the CPU reference: every 10 substeps of one instance,
//! the particle deepest inside the effector sphere and the most stretched structural edge, with
//! where they are relative to the effector's centre, the most stretched edge away from the grip
//! (what the health limit looks at), and how many edge/triangle pairs of the mesh cross.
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
        let mut deep = (f32::MIN, 0u32);
        for p in 0..PARTICLES {
            let d = EFFECTOR_RADIUS + prm.thickness - (v3(x[p as usize]) - c).length();
            if d > deep.0 {
                deep = (d, p);
            }
        }
        // The most stretched edge, and the most stretched one away from the grip (as the health
        // check tells them apart, cpu::GRIP_ZONE).
        let mut worst = (0.0f32, 0u32, 0u32);
        let mut off_grip = (0.0f32, 0u32, 0u32);
        for p in 0..PARTICLES {
            for q in [p + 1, p + GRID_N] {
                if q < PARTICLES && (q != p + 1 || p % GRID_N + 1 < GRID_N) {
                    let (a, b) = (v3(x[p as usize]), v3(x[q as usize]));
                    let s = (a - b).length() / CELL - 1.0;
                    if s > worst.0 {
                        worst = (s, p, q);
                    }
                    let at_grip = active && ((a - c).length() < cpu::GRIP_ZONE || (b - c).length() < cpu::GRIP_ZONE);
                    if !at_grip && s > off_grip.0 {
                        off_grip = (s, p, q);
                    }
                }
            }
        }
        let rel = |p: u32| (v3(x[p as usize]) - c) * 1e3;
        let ij = |p: u32| (p % GRID_N, p / GRID_N);
        let off = format!("off the grip {:?}-{:?} {:.0}% at z {:.1} mm, {:.1} mm from the effector's centre", ij(off_grip.1), ij(off_grip.2), off_grip.0 * 100.0, x[off_grip.1 as usize][2] * 1e3, rel(off_grip.1).length());
        if !active {
            println!("step {:4} effector lifted | {off} | crossing pairs {crossing}", b.step);
            return;
        }
        println!(
            "step {:4} c z {:.2} mm | deepest {:?} {:.2} mm at {:.1?} | worst edge {:?}-{:?} {:.0}% at {:.1?} / {:.1?} | {off} | crossing pairs {crossing}",
            b.step, c.z * 1e3, ij(deep.1), deep.0 * 1e3, rel(deep.1), ij(worst.1), ij(worst.2), worst.0 * 100.0, rel(worst.1), rel(worst.2)
        );
    });
}
