//! How one cloth comes to rest after the lift (CPU reference): at every check, the fastest
//! particle (grid i, j, height, speed and direction since the check before) and how many move
//! faster than the settle speed. `cargo run --release --example settle_probe -- INDEX` (seed 1,
//! or `SEED`).
use cloth_gpu::cloth::GRID_N;
use cloth_gpu::sim::{cpu, scenario, SimConfig};
fn main() {
    let idx: u64 = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(0);
    let seed: u64 = std::env::var("SEED").map(|s| s.parse().unwrap()).unwrap_or(1);
    let cfg = SimConfig::default();
    let (push, params) = cfg.reference_batch(seed, idx..idx + 1);
    println!("{:?}", push[0]);
    let s0 = scenario::settle_step(&params[0], cfg.dt);
    let mut b = cpu::CpuBatch::new(params.clone());
    let mut prev = b.positions.clone();
    b.run_to_end_watching(&cfg, 2000, &mut |b| {
        if !b.step.is_multiple_of(cfg.check_interval) {
            return;
        }
        let h = if b.step > s0 { cfg.settle_dt } else { cfg.dt } * cfg.check_interval as f32;
        let mut fast = 0;
        let mut best = (0.0f32, 0usize, [0f32; 3]);
        for (k, (p, q)) in b.positions.iter().zip(&prev).enumerate() {
            let d = [p[0] - q[0], p[1] - q[1], p[2] - q[2]];
            let v = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() / h;
            if v > cfg.settle_speed {
                fast += 1;
            }
            if v > best.0 {
                best = (v, k, d);
            }
        }
        prev = b.positions.clone();
        if b.step + 8 * cfg.check_interval >= s0 {
            let (v, k, d) = best;
            let p = b.positions[k];
            println!(
                "step {:4} ({:+4} after lift): fastest ({:2},{:2}) z {:.2} mm at {:.4} m/s dir ({:+.2},{:+.2},{:+.2}); {fast} above settle speed; done {}",
                b.step, b.step as i64 - s0 as i64, k as u32 % GRID_N, k as u32 / GRID_N, p[2] * 1e3, v,
                d[0] / (v * h), d[1] / (v * h), d[2] / (v * h), b.states[0].done
            );
        }
    });
}
