//! Prints, for one instance on the CPU reference, the effector and the particle nearest to it every
//! 20 substeps: `DT=0.001 SPEED=0.1 cargo run --release --example trace -- 3`.
use cloth_gpu::sim::{cpu, SimConfig};
fn main() {
    let mut cfg = SimConfig::default();
    if let Ok(dt) = std::env::var("DT") { cfg.dt = dt.parse().unwrap(); cfg.settle_dt = cfg.settle_dt.max(cfg.dt); }
    if let Ok(v) = std::env::var("SPEED") { cfg.scenario.push_speed = v.parse().unwrap(); }
    let idx: u64 = std::env::args().nth(1).map(|s| s.parse().unwrap()).unwrap_or(3);
    let (push, params) = cfg.reference_batch(1, idx..idx + 1);
    println!("{:?}", push[0]);
    let mut b = cpu::CpuBatch::new(params.clone());
    b.run_to_end_watching(&cfg, 400, &mut |b| {
        let s = b.step - 1;
        if s % 20 == 0 && s < 200 {
            let (c, act) = cpu::effector_at(&params[0], b.step as f32 * cfg.dt);
            // nearest particle to effector
            let mut best = (f32::MAX, 0usize);
            for (k, p) in b.positions.iter().enumerate() {
                let d = ((p[0] - c.x).powi(2) + (p[1] - c.y).powi(2)).sqrt();
                if d < best.0 { best = (d, k); }
            }
            let p = b.positions[best.1];
            let p0 = b.positions[0];
            println!("step {} eff ({:.4},{:.4},{:.4}) {} nearest #{} d={:.4} at ({:.4},{:.4},{:.4}) corner ({:.4},{:.4},{:.4}) done {} speed {:.3}",
                b.step, c.x, c.y, c.z, act, best.1, best.0, p[0], p[1], p[2], p0[0], p0[1], p0[2], b.states[0].done, b.states[0].max_speed);
        }
    });
    println!("stopped at {}, done {}", b.step, b.all_done());
}
