//! After a full run (CPU reference), follow the most stretched structural edge through one more
//! substep: its strain after prediction, after each constraint pass, and after contacts.
use cloth_gpu::cloth::{self, GRID_N, PARTICLES};
use cloth_gpu::sim::{cpu, SimConfig};
use glam::Vec3;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let idx: u64 = a[1].parse().unwrap();
    let cfg: SimConfig = cloth_gpu::config::Config::load(a.get(2).map(std::path::Path::new)).unwrap().sim;
    // The scenario under SCENARIO_CONFIG (default: the config given), then RELAX substeps more
    // under the config given with the effector gone, to see what holds strain
    // (`SCENARIO_CONFIG=a.toml RELAX=300 strain_probe 23 b.toml`).
    let scen = std::env::var("SCENARIO_CONFIG").map(|p| cloth_gpu::config::Config::load(Some(std::path::Path::new(&p))).unwrap().sim).unwrap_or(cfg.clone());
    // The stretch as the solver leaves it: the relaxation at rest would take it away.
    let scen = SimConfig { relax_iterations: 0, ..scen };
    let (_, params) = scen.reference_batch(1, idx..idx + 1);
    let out = cpu::run(&scen, &params, None).unwrap();
    let (_, mut params) = cfg.reference_batch(1, idx..idx + 1);
    // Effector gone and (from the second substep) settling, so compression is as soft as after
    // the lift: with the scenario's times the relaxation would run under stiff compression.
    params[0].start_x = 1.0; params[0].end_x = 1.0; params[0].grip_x = 1.0;
    (params[0].t_descend, params[0].t_push, params[0].t_dwell, params[0].t_lift) = (1e-6, 1e-6, 0.0, 1e-6);
    let relax: u32 = std::env::var("RELAX").map(|s| s.parse().unwrap()).unwrap_or(0);
    let mut b = cpu::CpuBatch::with_positions(params.clone(), out.positions.clone());
    for _ in 0..relax { b.substep(&cfg, false, true); }
    let x = &b.positions;
    let vel0 = b.velocities.clone();
    let v3 = |p: [f32; 4]| Vec3::new(p[0], p[1], p[2]);
    let mut worst = (0.0f32, 0u32, 0u32);
    for p in 0..PARTICLES {
        for q in [p + 1, p + GRID_N] {
            if q < PARTICLES && (q != p + 1 || p % GRID_N + 1 < GRID_N) {
                let s = (v3(x[p as usize]) - v3(x[q as usize])).length() / cloth::CELL - 1.0;
                if s > worst.0 { worst = (s, p, q); }
            }
        }
    }
    let (s0, ea, eb) = worst;
    let col = ea % GRID_N;
    let vertical = eb == ea + GRID_N;
    let line: Vec<String> = (0..GRID_N - 1).map(|t| {
        let (a, b) = if vertical { (t * GRID_N + col, (t + 1) * GRID_N + col) } else { ((ea / GRID_N) * GRID_N + t, (ea / GRID_N) * GRID_N + t + 1) };
        format!("{:+.0}%@{:.1}", ((v3(x[a as usize]) - v3(x[b as usize])).length() / cloth::CELL - 1.0) * 100.0, x[a as usize][2] * 1e3)
    }).collect();
    println!("line through the worst edge (strain@z mm): {}", line.join(" "));
    println!("worst edge {ea}-{eb} strain {:.2}% at z {:.2} mm, settled {}", s0 * 100.0, x[ea as usize][2] * 1e3, out.states[0].settled);
    let strain = |q: &[[f32; 4]]| (v3(q[ea as usize]) - v3(q[eb as usize])).length() / cloth::CELL - 1.0;
    let prm = &params[0];
    let dt = cfg.dt;
    // This substep's length (settle_dt once settling), as CpuBatch::substep takes it.
    let h = cloth_gpu::sim::scenario::step_dt(prm, cloth_gpu::sim::scenario::settle_step(prm, dt), b.step, dt);
    let mut q: Vec<[f32; 4]> = x.iter().zip(&vel0).map(|(a, b)| { let p = cpu::predict(v3(*a), v3(*b), prm, h); [p.x, p.y, p.z, 1.0] }).collect();
    println!("after predict {:.2}%", strain(&q) * 100.0);
    for (k, pass) in cloth::constraint_passes().iter().enumerate() {
        let settling = cpu::settling(prm, b.step, dt);
        for &[i, j] in &pass.edges {
            let (i, j) = (i as usize, j as usize);
            let [pi, pj] = cpu::project_edge(prm, pass.kind, [v3(q[i]), v3(q[j])], [v3(x[i]), v3(x[j])], [v3(b.start[i]), v3(b.start[j])], settling, h);
            q[i] = [pi.x, pi.y, pi.z, 1.0];
            q[j] = [pj.x, pj.y, pj.z, 1.0];
        }
        println!("after pass {k} (kind {}) {:.2}%", pass.kind, strain(&q) * 100.0);
    }
    let mut nx = x.clone();
    // The layer candidates: listed on this substep or kept from the last rebuild.
    let lists: Vec<Vec<u16>> = if cfg.rebuilds_grid(b.step) {
        cpu::layer_lists(x).0
    } else {
        b.layer_lists[..PARTICLES as usize].to_vec()
    };
    for p in 0..PARTICLES { nx[p as usize] = cpu::collide_particle(prm, x, &q, &lists[p as usize], p, b.step, dt, cfg.collides(b.step)).0; }
    println!("after contacts {:.2}%", strain(&nx) * 100.0);
    for p in [ea, eb] {
        let d = v3(nx[p as usize]) - v3(q[p as usize]);
        println!("  particle {p} ({},{}) moved by contacts {:.3} mm: {:?}", p % GRID_N, p / GRID_N, d.length() * 1e3, d * 1e3);
    }
}
