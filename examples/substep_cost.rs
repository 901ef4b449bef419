//! Wall time per substep of a batch partway through the reference scenario, for measuring solver
//! changes: `cargo run --release --example substep_cost -- [INSTANCES] [SUBSTEPS] [CONFIG.toml]`
//! (400, 300, the defaults).
//! Runs are noisy on a shared 2-core machine: compare the best of a few.
use cloth_gpu::gpu::{AdapterChoice, GpuContext};
use cloth_gpu::sim::{gpu::Simulator, SimConfig};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let n: u64 = a.get(1).map(|s| s.parse().unwrap()).unwrap_or(400);
    let steps: u32 = a.get(2).map(|s| s.parse().unwrap()).unwrap_or(300);
    let cfg: SimConfig = cloth_gpu::config::Config::load(a.get(3).map(std::path::Path::new)).unwrap().sim;
    let ctx = GpuContext::new(AdapterChoice::Auto).unwrap();
    let (_, params) = cfg.reference_batch(1, 0..n);
    let sim = Simulator::new(&ctx);
    let t = std::time::Instant::now();
    let c = sim.run_chunk(&ctx, &cfg, &params, None, Some(steps), &mut |_| {}).unwrap();
    c.read_states(&ctx).unwrap();
    let w = t.elapsed().as_secs_f64();
    println!("{n} instances, {} substeps: {:.1} ms/substep", c.substeps, 1e3 * w / c.substeps as f64);
}
