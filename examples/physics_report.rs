//! Per-instance outcome of the reference scenario on the GPU, for tuning: corner error against the
//! effector's end point, far-corner drift, rest strain, intersections, settling.
//! `[SEED=S] cargo run --release --example physics_report -- [CONFIG.toml] [COUNT]` (seed 1).
use cloth_gpu::cloth::{mesh, GRID_N, PARTICLES, rest_xy};
use cloth_gpu::gpu::{AdapterChoice, GpuContext};
use cloth_gpu::sim::{gpu::Simulator, SimConfig};
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let cfg: SimConfig = cloth_gpu::config::Config::load(a.get(1).filter(|s| !s.is_empty()).map(std::path::Path::new)).unwrap().sim;
    let count: u64 = a.get(2).map(|s| s.parse().unwrap()).unwrap_or(16);
    let ctx = GpuContext::new(AdapterChoice::Auto).unwrap();
    let seed: u64 = std::env::var("SEED").map(|s| s.parse().unwrap()).unwrap_or(1);
    let (pushes, params) = cfg.reference_batch(seed, 0..count);
    let t = std::time::Instant::now();
    let out = Simulator::new(&ctx).run(&ctx, &cfg, &params, &mut |_| {}).unwrap();
    let wall = t.elapsed().as_secs_f64();
    let [fx, fy] = rest_xy(GRID_N - 1, GRID_N - 1);
    let (mut ce, mut fe, mut rs, mut cs, mut si, mut st) = (vec![], vec![], vec![], vec![], 0, 0);
    for (k, p) in pushes.iter().enumerate() {
        let x = out.instance_positions(k);
        let c = x[0];
        let e = p.corner_end();
        let corner_err = ((c[0] - e[0]).powi(2) + (c[1] - e[1]).powi(2)).sqrt();
        let f = x[(PARTICLES - 1) as usize];
        let far = ((f[0] - fx).powi(2) + (f[1] - fy).powi(2)).sqrt();
        let strain = mesh::max_structural_strain(x);
        let squeeze = mesh::structural_strains(x).fold(0.0, f32::min);
        let inter = mesh::self_intersections(x);
        let zmax = x.iter().map(|p| p[2]).fold(0.0, f32::max);
        println!("#{k:2} dist {:4.1} mm angle {:4.1}: corner err {:5.1} mm, far drift {:4.1} mm, rest strain {:4.1}%, zmax {:4.1} mm, intersect {inter}, settled {}",
            p.distance * 1e3, p.angle_deg, corner_err * 1e3, far * 1e3, strain * 100.0, zmax * 1e3, out.states[k].settled);
        if std::env::var("DETAIL").ok().and_then(|d| d.parse::<usize>().ok()) == Some(k) { detail(x); }
        cs.push(-squeeze * 100.0); ce.push(corner_err.abs() * 1e3); fe.push(far * 1e3); rs.push(strain * 100.0); if inter > 0 { si += 1 }; st += out.states[k].settled;
    }
    let mean = |v: &Vec<f32>| v.iter().sum::<f32>() / v.len() as f32;
    let median = |v: &Vec<f32>| { let mut s = v.clone(); s.sort_by(f32::total_cmp); s[s.len() / 2] };
    let within = |v: &Vec<f32>, mm: f32| v.iter().filter(|&&e| e <= mm).count();
    let settle: Vec<u32> = params.iter().zip(&out.states).map(|(p, s)| s.done_step.saturating_sub(cloth_gpu::sim::scenario::settle_step(p, cfg.dt))).collect();
    let mut hist = [0u32; 11];
    for &s in &settle { hist[(s as usize / 20).min(10)] += 1; }
    eprintln!("settle substeps mean {:.1}, histogram per 20: {hist:?}", settle.iter().sum::<u32>() as f64 / count as f64);
    let active = out.states.iter().map(|s| s.done_step as f64).sum::<f64>() / count as f64;
    println!("MEAN corner err {:.1} mm (within 5 mm: {}, 1 cm: {}), far drift {:.1} mm, rest strain {:.2}% (median {:.2}, max {:.2}, under 1%: {}), compression median {:.2}% max {:.2}%, intersecting {si}/{count}, settled {st}/{count}, substeps {} (mean active {active:.0}), wall {wall:.1} s",
        mean(&ce), within(&ce, 5.0), within(&ce, 10.0), mean(&fe), mean(&rs), median(&rs), rs.iter().cloned().fold(0.0, f32::max), rs.iter().filter(|&&r| r < 1.0).count(), median(&cs), cs.iter().cloned().fold(0.0, f32::max), out.substeps);
}
// DETAIL=k: print instance k's stretched edges (grid coordinates, strain, heights).
fn detail(x: &[[f32; 4]]) {
    for a in 0..PARTICLES {
        for b in [a + 1, a + GRID_N] {
            if b >= PARTICLES || (b == a + 1 && a % GRID_N == GRID_N - 1) { continue; }
            let (p, q) = (x[a as usize], x[b as usize]);
            let l = ((p[0]-q[0]).powi(2) + (p[1]-q[1]).powi(2) + (p[2]-q[2]).powi(2)).sqrt() / cloth_gpu::cloth::CELL - 1.0;
            if l.abs() > 0.02 { println!("  ({:2},{:2})-({:2},{:2}) strain {:+5.1}% z {:.2}/{:.2} mm", a % GRID_N, a / GRID_N, b % GRID_N, b / GRID_N, l * 100.0, p[2]*1e3, q[2]*1e3); }
        }
    }
}

