//! How far the GPU and the CPU reference drift apart over the first 300 substeps of a push:
//! `cargo run --release --example compare`.
use cloth_gpu::gpu::{AdapterChoice, GpuContext};
use cloth_gpu::sim::{cpu, gpu::Simulator, SimConfig};
fn main() {
    let ctx = GpuContext::new(AdapterChoice::Auto).unwrap();
    let cfg = SimConfig::default();
    let (_, params) = cfg.reference_batch(7, 0..2);
    let sim = Simulator::new(&ctx);
    for steps in [1u32, 2, 4, 8, 16, 32, 40, 48, 64, 100, 150, 200, 300] {
        let g = sim.run_chunk(&ctx, &cfg, &params, None, Some(steps), &mut |_| {}).unwrap().read_positions(&ctx).unwrap();
        let c = cpu::run(&cfg, &params, Some(steps)).unwrap().positions;
        let (mut d, mut at) = (0f32, 0);
        for (k, (a, b)) in g.iter().zip(&c).enumerate() { for i in 0..3 { if (a[i]-b[i]).abs() > d { d = (a[i]-b[i]).abs(); at = k; } } }
        println!("{steps}: {d:e} at particle {at} gpu {:?} cpu {:?}", g[at], c[at]);
    }
}
