//! Each simulation kernel against its CPU twin, from the same state, so that a failure names the
//! kernel: the GPU runs a push to substep S and keeps what each kernel of substep S − 1 wrote
//! (`step_motion`'s motion, the constraint passes' predicted positions, the grid's counts, the
//! layer gather's separations, `collide` and `effector`'s positions and velocities, `edge_slack`'s
//! slack); the CPU reference runs to S − 1 and computes each of those with the function that
//! mirrors the kernel.

mod common;

use cloth_gpu::cloth::{self, HASH_DIM, PARTICLES};
use cloth_gpu::sim::cpu::{self, CpuBatch};
use cloth_gpu::sim::gpu::Simulator;
use cloth_gpu::sim::layout::StepMotion;
use cloth_gpu::sim::scenario::{settle_step, step_dt, step_time};
use cloth_gpu::sim::SimConfig;
use common::*;
use glam::Vec3;

/// Substeps the GPU runs: the push is under way (folds forming), and substep S − 1 rebuilds the
/// hash grid, so every kernel ran on it.
const S: u32 = 301;

fn floats(bytes: &[u8]) -> Vec<f32> {
    bytemuck::cast_slice(bytes).to_vec()
}

/// The bits of some floats: the kernels must agree to the bit, signed zeros included.
fn bits(v: &[f32]) -> Vec<u32> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn v3(p: [f32; 4]) -> Vec3 {
    Vec3::new(p[0], p[1], p[2])
}

#[test]
fn each_kernel_matches_its_cpu_twin() {
    let ctx = ctx();
    let cfg = SimConfig::default();
    let s = S - 1;
    assert!(cfg.rebuilds_grid(s) && cfg.collides(s), "substep {s} must rebuild the grid and separate layers");
    // The longest pushes of 16: they fold the corner over the cloth by substep S.
    let (pushes, all) = cfg.reference_batch(1, 0..16);
    let mut order: Vec<usize> = (0..16).collect();
    order.sort_by(|&a, &b| pushes[b].distance.total_cmp(&pushes[a].distance));
    let mut params: Vec<_> = order[..3].iter().map(|&k| all[k]).collect();
    // And a rectangular cloth (cells of 4.6 × 3.2 mm), its longest push.
    let rect =
        SimConfig { material: cloth::Material { size: [0.115, 0.08], ..Default::default() }, ..SimConfig::default() };
    let (rp, rall) = rect.reference_batch(1, 0..16);
    params.push(rall[(0..16).max_by(|&a, &b| rp[a].distance.total_cmp(&rp[b].distance)).unwrap()]);
    let chunk = Simulator::new(&ctx).run_chunk(&ctx, &cfg, &params, None, Some(S), &mut |_| {}).unwrap();
    assert_eq!(chunk.substeps, S);
    let mut cpu = CpuBatch::new(params.clone());
    cpu.run_to_end(&cfg, s);
    assert_eq!(cpu.step, s);
    let np = PARTICLES as usize;
    let passes = cloth::constraint_passes();
    let motion: Vec<StepMotion> = bytemuck::cast_slice(&chunk.read_named(&ctx, "motion").unwrap()).to_vec();
    let pred = floats(&chunk.read_named(&ctx, "pred").unwrap());
    let layer_out = floats(&chunk.read_named(&ctx, "layer_out").unwrap());
    let counts: Vec<u32> = bytemuck::cast_slice(&chunk.read_named(&ctx, "grid_count").unwrap()).to_vec();
    let slack = floats(&chunk.read_named(&ctx, "slack").unwrap());
    let (gx, gv) = (chunk.read_positions(&ctx).unwrap(), chunk.read_velocities(&ctx).unwrap());
    let mut layered = 0;
    for (k, prm) in params.iter().enumerate() {
        let r = k * np..(k + 1) * np;
        let (x, v, x0) = (&cpu.positions[r.clone()], &cpu.velocities[r.clone()], &cpu.start[r.clone()]);
        let dt = cfg.dt;

        // step_motion.
        let s0 = settle_step(prm, dt);
        let h = step_dt(prm, s0, s, dt);
        let (c0, _) = cpu::effector_at(prm, step_time(prm, s0, s, dt));
        let t1 = step_time(prm, s0, s + 1, dt);
        let (c1, active) = cpu::effector_at(prm, t1);
        let m = motion[k];
        assert_eq!(
            bits(&[m.c0_x, m.c0_y, m.c0_z, m.c1_x, m.c1_y, m.c1_z]),
            bits(&[c0.x, c0.y, c0.z, c1.x, c1.y, c1.z]),
            "step_motion: effector of cloth {k}"
        );
        assert_eq!(
            bits(&[m.c1_active, m.t_next, m.dt]),
            bits(&[active as u32 as f32, t1, h]),
            "step_motion: clock of cloth {k}"
        );
        assert_eq!(m.settling, (s >= s0) as u32, "step_motion: settling flag of cloth {k}");

        // edge_slack, from the start positions, in the passes' edge order.
        let mut e = 0;
        for pass in &passes {
            for &[a, b] in &pass.edges {
                let want = (v3(x0[a as usize]) - v3(x0[b as usize])).length().min(cpu::pass_rest(prm, pass));
                assert_eq!(
                    slack[k * cloth::EDGES as usize + e].to_bits(),
                    want.to_bits(),
                    "edge_slack: cloth {k}, edge {e}"
                );
                e += 1;
            }
        }

        // The constraint passes: predict, then every pass in order.
        let mut q: Vec<[f32; 4]> = x
            .iter()
            .zip(v)
            .map(|(a, b)| {
                let p = cpu::predict(v3(*a), v3(*b), prm, h);
                [p.x, p.y, p.z, 1.0]
            })
            .collect();
        for pass in (0..cfg.iterations).flat_map(|_| passes.iter()) {
            for &[a, b] in &pass.edges {
                let (a, b) = (a as usize, b as usize);
                let [pa, pb] = cpu::project_edge(
                    prm,
                    (pass.kind, cpu::pass_rest(prm, pass)),
                    [v3(q[a]), v3(q[b])],
                    [v3(x[a]), v3(x[b])],
                    [v3(x0[a]), v3(x0[b])],
                    s >= s0,
                    h,
                );
                (q[a], q[b]) = ([pa.x, pa.y, pa.z, 1.0], [pb.x, pb.y, pb.z, 1.0]);
            }
        }
        for p in 0..np {
            assert_eq!(
                bits(&pred[4 * (k * np + p)..4 * (k * np + p) + 3]),
                bits(&q[p][..3]),
                "constraints: cloth {k}, particle {p}"
            );
        }

        // Grid insert: each wrapped cell's particle count, from the start-of-substep positions.
        let mut want = vec![0u32; (HASH_DIM * HASH_DIM) as usize];
        for p in x {
            let (cx, cy) = cpu::hash_cell(v3(*p), prm.hash_cell);
            want[cy as usize * HASH_DIM as usize + cx as usize] += 1;
        }
        let cells = (HASH_DIM * HASH_DIM) as usize;
        assert_eq!(&counts[k * cells..(k + 1) * cells], &want[..], "grid insert: cloth {k}");

        // The layer gather (with the lists `gather_build` made at this rebuild).
        let (lists, overflow) = cpu::layer_lists(prm, x);
        assert!(!overflow);
        for p in 0..np {
            let g = &layer_out[4 * (k * np + p)..4 * (k * np + p) + 4];
            let c = cpu::layer_separation(prm, x, &q, &lists[p], p as u32, true);
            match c {
                Some((nrm, sep)) if sep != 0.0 => {
                    layered += 1;
                    assert_eq!(bits(g), bits(&[nrm.x, nrm.y, nrm.z, sep]), "layer gather: cloth {k}, particle {p}");
                }
                _ => assert_eq!(g[3], 0.0, "layer gather: cloth {k}, particle {p} (the CPU finds no separation)"),
            }
        }

        // collide and effector: the substep's end.
        for p in 0..np {
            let (xn, vn) = cpu::collide_particle(
                prm,
                x,
                &q,
                &lists[p],
                p as u32,
                &cpu::Substep { step: s, dt, collide: true }.clock(prm),
            );
            assert_eq!(
                (bits(&gx[k * np + p]), bits(&gv[k * np + p])),
                (bits(&xn), bits(&vn)),
                "collide/effector: cloth {k}, particle {p}"
            );
        }
    }
    assert!(layered > 0, "no particle was separated from another layer: the test would not see the gather");
}
