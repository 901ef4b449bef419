//! The GPU simulator against its CPU reference and against what a cloth must do.
//! Run with `cargo nextest run --release` (one process per test: see the README).

mod common;
use cloth_gpu::cloth::{self, mesh, PARTICLES};
use cloth_gpu::infra::gpu_context::GpuContext;
use cloth_gpu::sim::gpu::{ConstraintKernel, Simulator};
use cloth_gpu::sim::health::{assess, HealthFlag, HealthLimits};
use cloth_gpu::sim::layout::InstanceParams;
use cloth_gpu::sim::{cpu, initial_positions, SimConfig};
use common::*;

/// After this many substeps the effector has descended, pressed and pushed about 28 mm.
const COMPARE_STEPS: u32 = 200;
/// GPU and CPU differ only where the driver fuses a multiply-add; over 200 substeps of contact they
/// agree to 10 µm. Later, a last-bit difference can flip a threshold (static vs kinetic friction,
/// buckling onset) and the two diverge by millimetres, as any chaotic contact simulation does.
const TOLERANCE_M: f32 = 1e-5;

#[test]
fn gpu_matches_cpu_reference_after_hundreds_of_substeps() {
    let ctx = ctx();
    let cfg = SimConfig::default();
    let (_, params) = cfg.reference_batch(7, 0..2);
    let sim = Simulator::new(&ctx);
    let chunk = sim.run_chunk(&ctx, &cfg, &params, None, Some(COMPARE_STEPS), &mut |_| {}).unwrap();
    let gpu = chunk.read_positions(&ctx).unwrap();
    let cpu = cpu::run(&cfg, &params, Some(COMPARE_STEPS)).unwrap();
    assert_eq!(chunk.substeps, COMPARE_STEPS);
    assert_eq!(cpu.substeps, COMPARE_STEPS);
    let moved = max_abs_diff(&cpu.positions, &params.iter().flat_map(initial_positions).collect::<Vec<_>>());
    assert!(moved > 1e-3, "the effector must have moved the cloth (moved {moved} m)");
    let diff = max_abs_diff(&gpu, &cpu.positions);
    eprintln!("max |GPU − CPU| after {COMPARE_STEPS} substeps: {diff:e} m (cloth moved up to {moved:e} m)");
    assert!(diff < TOLERANCE_M, "GPU and CPU differ by {diff} m");
    // The checks saw the same cloth: strain with and without the grip, penetrations.
    let states = chunk.read_states(&ctx).unwrap();
    for (g, c) in states.iter().zip(&cpu.states) {
        let near = |a: f32, b: f32| (a - b).abs() <= 1e-3 * a.abs().max(1e-6);
        assert!(
            near(g.max_strain, c.max_strain) && near(g.max_strain_off_grip, c.max_strain_off_grip),
            "GPU {g:?}\nCPU {c:?}"
        );
        assert!(
            near(g.max_effector_penetration, c.max_effector_penetration)
                && near(g.max_ground_penetration, c.max_ground_penetration),
            "GPU {g:?}\nCPU {c:?}"
        );
        assert!(g.max_strain_off_grip < g.max_strain, "the effector pushed: the grip's edges stretch most ({g:?})");
    }
}

/// Runs `steps` substeps from `start` on the GPU and on the CPU reference, asserts that they agree
/// within the tolerance, and returns the GPU's positions.
fn gpu_matching_cpu_from(
    ctx: &GpuContext,
    cfg: &SimConfig,
    params: &[InstanceParams],
    start: &[[f32; 4]],
    steps: u32,
) -> Vec<[f32; 4]> {
    let gpu = Simulator::new(ctx)
        .run_chunk(ctx, cfg, params, Some(start), Some(steps), &mut |_| {})
        .unwrap()
        .read_positions(ctx)
        .unwrap();
    let mut cpu = cpu::CpuBatch::with_positions(params.to_vec(), start.to_vec());
    for _ in 0..steps {
        cpu.substep(cfg, false, cfg.collides(cpu.step));
    }
    let diff = max_abs_diff(&gpu, &cpu.positions);
    assert!(diff < TOLERANCE_M, "GPU and CPU differ by {diff} m");
    gpu
}

/// A corner folded flat over the cloth, 1 mm above it (closer than the layer distance): the layer
/// pass lifts the flap off the layer below. The GPU skips the layer gather where a particle's hash
/// neighbourhood holds only its grid neighbours; the CPU reference always runs it, so agreement here
/// shows the shortcut changes nothing.
#[test]
fn gpu_separates_folded_layers_like_the_cpu_reference() {
    let ctx = ctx();
    let cfg = SimConfig::default();
    let params = vec![idle_params(&cfg, 1, 0)];
    let rest = initial_positions(&params[0]);
    let mut start = rest.clone();
    // Particles with i + j < 8 are mirrored across the line i + j = 8 onto the cloth.
    let n = N as usize;
    let flap: Vec<usize> = (0..n * n).filter(|p| p % n + p / n < 8).collect();
    for &p in &flap {
        let (i, j) = (p % n, p / n);
        let under = rest[(8 - i) * n + (8 - j)];
        start[p] = [under[0], under[1], under[2] + 0.001, 1.0];
    }
    let gpu = gpu_matching_cpu_from(&ctx, &cfg, &params, &start, 20);
    // Gravity alone would lower the flap; the layer below must have pushed it up.
    let mean_z = |x: &[[f32; 4]]| flap.iter().map(|&p| x[p][2]).sum::<f32>() / flap.len() as f32;
    assert!(mean_z(&gpu) > mean_z(&start) + 2e-4, "flap at {} m, started at {} m", mean_z(&gpu), mean_z(&start));
}

/// A cloth that starts a motion crumpled in its plane (every row squeezed to 80 % of its rest
/// width) is slack while the effector is in play: it must not spring back out while the effector
/// is still descending (stiff compression, measured against the start). Once it has lifted, the
/// soft compression of settling holds below about the rest length whatever the start
/// (`SETTLE_SLACK`), as it does for a cloth pushed from flat, so the squeezed cloth widens towards
/// its rest width without passing it. The GPU must match the CPU reference through both phases.
/// Bending is made negligible: its two-cell constraints are elastic and would unfold the crumple.
#[test]
fn a_crumpled_cloth_is_slack_while_pushed_and_settles_as_from_flat_and_gpu_matches_cpu() {
    let ctx = ctx();
    let mut cfg = SimConfig::default();
    cfg.material.bend_compliance = 1e3;
    // Still descending through the 20 substeps below (the default descent is 15 ms).
    let pushed = InstanceParams { t_descend: 0.03, ..idle_params(&cfg, 1, 0) };
    // No push phase at all, so the tether (which would pull the cloth towards the parked effector) never acts.
    let lifted = InstanceParams { t_push: 0.0, ..settling_params(&cfg, 1, 0) };
    assert!(pushed.t_descend > 0.02, "the first cloth's effector is still descending for 20 substeps");
    let params = vec![pushed, lifted];
    let squeeze = |p: [f32; 4]| [p[0] * 0.8, p[1], p[2], 1.0];
    let start: Vec<[f32; 4]> = params.iter().flat_map(initial_positions).map(squeeze).collect();
    let gpu = gpu_matching_cpu_from(&ctx, &cfg, &params, &start, 20);
    let n = PARTICLES as usize;
    let width = |x: &[[f32; 4]]| {
        x.iter().map(|p| p[0]).fold(f32::MIN, f32::max) - x.iter().map(|p| p[0]).fold(f32::MAX, f32::min)
    };
    let (pushed, settling) = (width(&gpu[..n]), width(&gpu[n..]));
    assert!(
        (pushed - 0.8 * cloth::SIZE).abs() < 2e-4,
        "pushed cloth: width {pushed} m, started at {} m",
        0.8 * cloth::SIZE
    );
    assert!(
        settling > 0.8 * cloth::SIZE + 1e-3 && settling < cloth::SIZE + 1e-4,
        "settling cloth: width {settling} m, from {} m towards {} m",
        0.8 * cloth::SIZE,
        cloth::SIZE
    );
}

/// Finished cloths are no longer dispatched while the rest of their chunk runs on; they must keep
/// exactly the positions they finished with. Cloth A is cut off by its settle cap while still
/// falling, at the end of the first submission; B falls on. A read after an odd number of substeps
/// (the other position buffer) must equal A run alone (both relaxed when they retire). The
/// substeps stay `dt` long while settling, so A's cap falls where the arithmetic below puts it.
#[test]
fn a_cloth_finished_early_keeps_its_final_positions() {
    use cloth_gpu::sim::gpu::SUBMIT_STEPS;
    let ctx = ctx();
    let base = SimConfig::default();
    let cfg = SimConfig { settle_dt: base.dt, ..base };
    let mut a = settling_params(&cfg, 1, 0);
    let mut b = a;
    // Done at the check after substep SUBMIT_STEPS, not at the one before.
    a.t_settle_max = (SUBMIT_STEPS - cfg.check_interval / 2) as f32 * cfg.dt - 0.003;
    b.t_settle_max = 1.0;
    let dropped = |prm: &InstanceParams| {
        initial_positions(prm).into_iter().map(|p| [p[0], p[1], p[2] + 0.02, 1.0]).collect::<Vec<_>>()
    };
    let sim = Simulator::new(&ctx);
    let alone = sim.run_chunk(&ctx, &cfg, &[a], Some(&dropped(&a)), None, &mut |_| {}).unwrap();
    assert_eq!(alone.substeps, SUBMIT_STEPS, "A must finish at the end of the first submission");
    let start: Vec<[f32; 4]> = [dropped(&a), dropped(&b)].concat();
    let limit = SUBMIT_STEPS + 7;
    let both = sim.run_chunk(&ctx, &cfg, &[a, b], Some(&start), Some(limit), &mut |_| {}).unwrap();
    assert_eq!(both.substeps, limit);
    let (x_alone, x_both) = (alone.read_positions(&ctx).unwrap(), both.read_positions(&ctx).unwrap());
    let n = PARTICLES as usize;
    assert!(max_abs_diff(&x_alone, &start[..n]) > 1e-3, "A must have been falling");
    assert_eq!(x_both[..n], x_alone[..], "A changed after it finished");
    assert_eq!(both.read_states(&ctx).unwrap()[0].done_step, SUBMIT_STEPS);
}

/// A cloth that is done gets its stretch relaxed, on the GPU as on the CPU reference: a cloth laid
/// on the table 6 % too wide, done after one check, ends at its rest length; with the relaxation
/// off it is still stretched (static friction holds it over those few substeps).
#[test]
fn done_cloths_are_relaxed_to_rest_length_like_the_cpu_reference() {
    let ctx = ctx();
    let cfg = SimConfig::default();
    let mut prm = settling_params(&cfg, 1, 0);
    prm.t_settle_max = 0.002;
    let params = vec![prm];
    let start: Vec<[f32; 4]> = initial_positions(&prm).into_iter().map(|p| [p[0] * 1.06, p[1], p[2], 1.0]).collect();
    let sim = Simulator::new(&ctx);
    let run = |cfg: &SimConfig| {
        sim.run_chunk(&ctx, cfg, &params, Some(&start), None, &mut |_| {}).unwrap().read_positions(&ctx).unwrap()
    };
    let gpu = run(&cfg);
    let unrelaxed = run(&SimConfig { relax_iterations: 0, ..cfg.clone() });
    let mut cpu = cpu::CpuBatch::with_positions(params.clone(), start.clone());
    cpu.run_to_end(&cfg, cfg.max_substeps(&params));
    assert!(cpu.all_done());
    assert!(
        mesh::max_structural_strain(&cfg.material, &unrelaxed) > 0.03,
        "unrelaxed stretch {}",
        mesh::max_structural_strain(&cfg.material, &unrelaxed)
    );
    assert!(
        mesh::max_structural_strain(&cfg.material, &gpu) < 1e-3,
        "GPU: stretch {} left",
        mesh::max_structural_strain(&cfg.material, &gpu)
    );
    assert!(
        mesh::max_structural_strain(&cfg.material, &cpu.positions) < 1e-3,
        "CPU: stretch {} left",
        mesh::max_structural_strain(&cfg.material, &cpu.positions)
    );
    let diff = max_abs_diff(&gpu, &cpu.positions);
    assert!(diff < TOLERANCE_M, "GPU and CPU differ by {diff} m");
    // Retired after an odd number of substeps (the other position buffer holds the latest): the
    // same relaxed cloth.
    let done_step = cpu.states[0].done_step;
    let odd = sim.run_chunk(&ctx, &cfg, &params, Some(&start), Some(done_step + 1), &mut |_| {}).unwrap();
    assert_eq!((odd.substeps % 2, odd.read_states(&ctx).unwrap()[0].done_step), (1, done_step));
    assert!(odd.read_positions(&ctx).unwrap() == gpu, "relaxed into the wrong buffer at odd parity");
    // Never below the table.
    assert!(gpu.iter().all(|p| p[2] >= prm.thickness), "a particle below the table");
}

#[test]
fn gpu_settle_decisions_match_the_cpu_reference() {
    let ctx = ctx();
    let cfg = SimConfig::default();
    // A flat cloth at rest, and one let go 3 mm above the table: the first is still at its first
    // check after the lift time, the second once it has landed (displacement since the previous
    // check, so the GPU must carry each check's positions to the next).
    let prm = settling_params(&cfg, 1, 0);
    let params = vec![prm, prm];
    let mut start: Vec<[f32; 4]> = params.iter().flat_map(initial_positions).collect();
    for p in &mut start[PARTICLES as usize..] {
        p[2] += 0.003;
    }
    let sim = Simulator::new(&ctx);
    let gpu = sim.run_chunk(&ctx, &cfg, &params, Some(&start), None, &mut |_| {}).unwrap().read_states(&ctx).unwrap();
    let mut cpu = cpu::CpuBatch::with_positions(params.clone(), start);
    cpu.run_to_end(&cfg, cfg.max_substeps(&params));
    let first_check =
        (cloth_gpu::sim::scenario::settle_start(&params[0]) / cfg.dt) as u32 / cfg.check_interval * cfg.check_interval;
    for (g, c) in gpu.iter().zip(&cpu.states) {
        assert_eq!((g.done, g.settled), (1, 1), "{g:?}");
        assert_eq!((c.done, c.settled), (1, 1), "{c:?}");
        assert!(g.done_step.abs_diff(c.done_step) <= cfg.check_interval, "GPU {g:?} CPU {c:?}");
    }
    assert!(gpu[0].done_step <= first_check + 2 * cfg.check_interval, "a still cloth settles at once: {:?}", gpu[0]);
    assert!(gpu[1].done_step > gpu[0].done_step, "the dropped cloth needs time to land: {:?}", gpu[1]);
}

#[test]
fn flat_cloth_at_rest_stays_flat_and_still() {
    let ctx = ctx();
    let cfg = SimConfig::default();
    let params = vec![idle_params(&cfg, 1, 0)];
    let sim = Simulator::new(&ctx);
    let chunk = sim.run_chunk(&ctx, &cfg, &params, None, Some(500), &mut |_| {}).unwrap();
    let x = chunk.read_positions(&ctx).unwrap();
    let v = chunk.read_velocities(&ctx).unwrap();
    let rest = initial_positions(&params[0]);
    let drift = max_abs_diff(&x, &rest);
    let speed = v.iter().map(|p| xyz(*p).length()).fold(0.0, f32::max);
    assert!(drift < 1e-5, "a resting cloth drifted {drift} m");
    assert!(speed < 1e-3, "a resting cloth moves at {speed} m/s");
}

#[test]
fn dropped_cloth_lands_and_comes_to_rest_on_the_table() {
    drop_test(0.0);
}

#[test]
fn tilted_dropped_cloth_lands_mostly_flat() {
    drop_test(0.1);
}

fn drop_test(tilt: f32) {
    let ctx = ctx();
    let cfg = SimConfig::default();
    let prm = idle_params(&cfg, 1, 0);
    // 2 cm up, tilted by `tilt` (m per m across the cloth).
    let start: Vec<[f32; 4]> =
        initial_positions(&prm).into_iter().map(|p| [p[0], p[1], p[2] + 0.02 + tilt * p[0], 1.0]).collect();
    let sim = Simulator::new(&ctx);
    let chunk = sim.run_chunk(&ctx, &cfg, &[prm], Some(&start), Some(800), &mut |_| {}).unwrap();
    let x = chunk.read_positions(&ctx).unwrap();
    let v = chunk.read_velocities(&ctx).unwrap();
    let st = chunk.read_states(&ctx).unwrap()[0];
    assert_eq!(st.non_finite, 0);
    let zmin = x.iter().map(|p| p[2]).fold(f32::MAX, f32::min);
    let zmax = x.iter().map(|p| p[2]).fold(f32::MIN, f32::max);
    let speed = v.iter().map(|p| xyz(*p).length()).fold(0.0, f32::max);
    assert!(zmin >= prm.thickness - 1e-6, "tunnelled into the table: z = {zmin}");
    // It may land wrinkled, but it is down: lower than anywhere it started, mostly flat on the table.
    let on_table = x.iter().filter(|p| p[2] < prm.thickness + 0.001).count() as f32 / x.len() as f32;
    eprintln!("highest particle {:.1} mm, {:.0}% within 1 mm of the table", 1e3 * zmax, 100.0 * on_table);
    assert!(zmax < 0.015, "did not come down onto the table: z = {zmax}");
    assert!(on_table > 0.6, "only {on_table} of the cloth lies on the table");
    assert!(speed < 0.02, "still moving at {speed} m/s");
    assert!(
        mesh::max_structural_strain(&cfg.material, &x) < 0.05,
        "exploded: strain {}",
        mesh::max_structural_strain(&cfg.material, &x)
    );
}

#[test]
fn repeat_runs_are_bit_identical() {
    let ctx = ctx();
    let cfg = SimConfig::default();
    let (_, params) = cfg.reference_batch(11, 0..8);
    let sim = Simulator::new(&ctx);
    let a = sim.run_chunk(&ctx, &cfg, &params, None, Some(400), &mut |_| {}).unwrap().read_positions(&ctx).unwrap();
    let b = sim.run_chunk(&ctx, &cfg, &params, None, Some(400), &mut |_| {}).unwrap().read_positions(&ctx).unwrap();
    assert!(max_abs_diff(&a, &initial_positions(&params[0]).repeat(8)) > 1e-3, "nothing moved");
    assert!(bytemuck::cast_slice::<_, u8>(&a) == bytemuck::cast_slice::<_, u8>(&b), "two runs differ");
}

#[test]
fn both_constraint_kernels_give_bit_identical_results() {
    let ctx = ctx();
    let cfg = SimConfig::default();
    // 20 cloths: more than one workgroup of the per-cloth kernel, the last one partly empty.
    let (_, params) = cfg.reference_batch(13, 0..20);
    let run = |kernel| {
        let sim = Simulator::with_kernel(&ctx, kernel);
        assert_eq!(sim.kernel, kernel);
        sim.run_chunk(&ctx, &cfg, &params, None, Some(400), &mut |_| {}).unwrap().read_positions(&ctx).unwrap()
    };
    let a = run(ConstraintKernel::Workgroup);
    let b = run(ConstraintKernel::PerCloth);
    assert!(max_abs_diff(&a, &initial_positions(&params[0]).repeat(20)) > 1e-3, "nothing moved");
    assert!(bytemuck::cast_slice::<_, u8>(&a) == bytemuck::cast_slice::<_, u8>(&b), "the kernels differ");
}

#[test]
fn instance_k_of_a_batch_of_1000_equals_instance_k_alone() {
    let ctx = ctx();
    let cfg = SimConfig::default();
    let k = 617u64;
    let (_, batch) = cfg.reference_batch(5, 0..1000);
    let (_, alone) = cfg.reference_batch(5, k..k + 1);
    assert_eq!(batch[k as usize], alone[0], "(seed, index) must give the same draw");
    let sim = Simulator::new(&ctx);
    let steps = Some(240);
    let all = sim.run_chunk(&ctx, &cfg, &batch, None, steps, &mut |_| {}).unwrap().read_positions(&ctx).unwrap();
    let one = sim.run_chunk(&ctx, &cfg, &alone, None, steps, &mut |_| {}).unwrap().read_positions(&ctx).unwrap();
    let np = PARTICLES as usize;
    let from_batch = &all[k as usize * np..(k as usize + 1) * np];
    assert!(max_abs_diff(from_batch, &initial_positions(&alone[0])) > 1e-3, "nothing moved");
    assert!(bytemuck::cast_slice::<_, u8>(from_batch) == bytemuck::cast_slice::<_, u8>(&one), "instance {k} differs");
}

#[test]
fn health_flags_fire_on_deliberately_broken_instances() {
    let ctx = ctx();
    let cfg = SimConfig::default();
    let good = idle_params(&cfg, 1, 0);
    let mut nan = good;
    nan.gravity = f32::NAN;
    let mut torn = good;
    torn.stretch_compliance = 1e3;
    let params = vec![good, nan, torn, good];
    let mut start: Vec<[f32; 4]> = params.iter().flat_map(initial_positions).collect();
    // Tear instance 2: one particle 3 cm above its place; a near-rubber cloth cannot close it fast.
    start[2 * PARTICLES as usize + 300][2] += 0.03;
    // Instance 3 starts crushed into a 2.6 mm square, far more particles than a hash cell holds.
    for p in 0..PARTICLES as usize {
        let (i, j) = (p % N as usize, p / N as usize);
        start[3 * PARTICLES as usize + p] = [1e-4 * i as f32, 1e-4 * j as f32, 0.0005 + 1e-4 * (p % 7) as f32, 1.0];
    }
    let sim = Simulator::new(&ctx);
    let chunk = sim.run_chunk(&ctx, &cfg, &params, Some(&start), Some(64), &mut |_| {}).unwrap();
    let x = chunk.read_positions(&ctx).unwrap();
    let states = chunk.read_states(&ctx).unwrap();
    let np = PARTICLES as usize;
    let h: Vec<_> = (0..4)
        .map(|k| assess(&cfg, &cfg.material, &HealthLimits::default(), &states[k], &x[k * np..(k + 1) * np]))
        .collect();
    assert!(h[0].ok(), "healthy instance flagged: {:?}", h[0].flags);
    assert!(h[1].non_finite && h[1].flags.contains(&HealthFlag::NonFinite), "{:?}", h[1].flags);
    assert_eq!(states[1].done, 1, "a non-finite instance stops stepping");
    assert!(h[2].flags.iter().any(|f| matches!(f, HealthFlag::Strain { .. })), "{:?}", h[2].flags);
    assert!(h[3].hash_overflow && h[3].flags.contains(&HealthFlag::Overflow), "{:?}", h[3].flags);
    assert!(!h[0].hash_overflow && !h[2].hash_overflow);
}

/// A cloth crushed into a 2.6 mm square: its hash cells hold far more particles than their slots
/// and every particle has far more layer candidates than its list holds. The GPU, which fills the
/// cells in its atomics' order, still lists what the reference lists (it scans the cloth where a
/// cell is full, and a full list keeps the lowest indices), so the two agree to the bit and the
/// run is flagged on both.
#[test]
fn overflowing_cells_and_lists_give_the_cpu_reference_to_the_bit() {
    let ctx = ctx();
    let cfg = SimConfig::default();
    let params = vec![idle_params(&cfg, 1, 0), idle_params(&cfg, 1, 1)];
    let mut start: Vec<[f32; 4]> = params.iter().flat_map(initial_positions).collect();
    for p in 0..PARTICLES as usize {
        let (i, j) = (p % N as usize, p / N as usize);
        start[PARTICLES as usize + p] = [1e-4 * i as f32, 1e-4 * j as f32, 0.0005 + 1e-4 * (p % 7) as f32, 1.0];
    }
    let steps = 48;
    let chunk = Simulator::new(&ctx).run_chunk(&ctx, &cfg, &params, Some(&start), Some(steps), &mut |_| {}).unwrap();
    let (gx, gs) = (chunk.read_positions(&ctx).unwrap(), chunk.read_states(&ctx).unwrap());
    let mut cpu = cpu::CpuBatch::with_positions(params.clone(), start.clone());
    cpu.run_to_end(&cfg, steps);
    let crushed = &cpu.positions[PARTICLES as usize..];
    assert!(crushed.iter().flatten().all(|v| v.is_finite()));
    assert!(max_abs_diff(crushed, &start[PARTICLES as usize..]) > 1e-4, "the crushed cloth must move");
    let (lists, overflow) = cpu::layer_lists(&params[1], &start[PARTICLES as usize..]);
    assert!(overflow && lists.iter().any(|l| l.len() == cloth::LAYER_LIST_CAPACITY as usize));
    assert_eq!((gs[0].hash_overflow, gs[1].hash_overflow), (0, 1));
    assert!(
        bytemuck::cast_slice::<_, u8>(&gx) == bytemuck::cast_slice::<_, u8>(&cpu.positions),
        "{:e} m apart",
        max_abs_diff(&gx, &cpu.positions)
    );
    assert_eq!(bytemuck::cast_slice::<_, u8>(&gs), bytemuck::cast_slice::<_, u8>(&cpu.states));
}

#[test]
fn chunking_to_a_small_limit_gives_the_same_result() {
    let ctx = ctx();
    let cfg = SimConfig::default();
    let (_, params) = cfg.reference_batch(2, 0..5);
    let mut sim = Simulator::new(&ctx);
    let whole = sim.run(&ctx, &cfg, &params, &mut |_| {}).unwrap();
    sim.max_chunk = 2;
    let mut chunks = 0;
    let split = sim.run(&ctx, &cfg, &params, &mut |_| chunks += 1).unwrap();
    assert_eq!(chunks, 3);
    assert!(bytemuck::cast_slice::<_, u8>(&whole.positions) == bytemuck::cast_slice::<_, u8>(&split.positions));
    assert_eq!(whole.states, split.states);
}

/// The pushed corner must end near the effector's end point while the far corner barely moves.
#[test]
fn pushed_corner_ends_near_the_effector_end_point() {
    let ctx = ctx();
    let cfg = SimConfig::default();
    let (pushes, params) = cfg.reference_batch(3, 0..16);
    let out = Simulator::new(&ctx).run(&ctx, &cfg, &params, &mut |_| {}).unwrap();
    let mut errors = Vec::new();
    for (k, push) in pushes.iter().enumerate() {
        let x = out.instance_positions(k);
        let end = glam::Vec2::new(push.end[0], push.end[1]);
        let c = corner(x);
        let dist = (glam::Vec2::new(c.x, c.y) - end).length();
        eprintln!("instance {k}: push {:.0} mm, corner {:.1} mm from the end point", 1e3 * push.distance, 1e3 * dist);
        errors.push(dist);
        let [fx, fy] = cfg.material.rest_xy(N - 1, N - 1);
        let far = far_corner(x);
        assert!(
            (glam::Vec2::new(far.x, far.y) - glam::Vec2::new(fx, fy)).length() < 0.003,
            "instance {k}: far corner moved"
        );
    }
    let worst = errors.iter().cloned().fold(0.0, f32::max);
    assert!(worst < 0.008, "a corner ended {:.1} mm from the effector's end point", 1e3 * worst);
}

/// The settled cloths of 16 pushes (seed 4).
fn settled_pushes(cfg: &SimConfig) -> Vec<Vec<[f32; 4]>> {
    let ctx = ctx();
    let (_, params) = cfg.reference_batch(4, 0..16);
    let out = Simulator::new(&ctx).run(&ctx, cfg, &params, &mut |_| {}).unwrap();
    (0..params.len()).map(|k| out.instance_positions(k).to_vec()).collect()
}

/// After settling (and the stretch relaxation), edges are back at rest length.
#[test]
fn settled_cloth_has_rest_strain_under_one_percent() {
    let cfg = SimConfig::default();
    for (k, x) in settled_pushes(&cfg).iter().enumerate() {
        assert!(
            mesh::max_structural_strain(&cfg.material, x) < 0.01,
            "instance {k}: rest strain {}",
            mesh::max_structural_strain(&cfg.material, x)
        );
    }
}

/// After settling, the layers of a fold do not cross: none of these 16 pushes (seed 4). Not a
/// guarantee for every push: over 1280 pushes of seeds 1–3, 52 still end with crossing layers
/// (README, known limitations); before the gentler layer push while settling 90 did, and one of
/// these 16.
#[test]
fn settled_folds_do_not_interpenetrate() {
    for (k, x) in settled_pushes(&SimConfig::default()).iter().enumerate() {
        assert_eq!(mesh::self_intersections(x), 0, "instance {k} interpenetrates");
    }
}

#[test]
fn bench_sim_rows_carry_the_documented_keys() {
    let ctx = ctx();
    let cfg = SimConfig::default();
    let mut emitted = 0;
    let rows = cloth_gpu::bench::bench_sim(&ctx, &cfg, &[1], 1, 1, 1, &mut |_| emitted += 1).unwrap();
    assert_eq!(
        (rows.len(), emitted),
        (4, 4),
        "a GPU row, the Rust reference in lanes on every core and on one thread, the scalar one"
    );
    let (gpu, parallel, one, cpu) = (&rows[0], &rows[1], &rows[2], &rows[3]);
    let solvers: Vec<&str> = rows.iter().map(|r| r.solver.as_str()).collect();
    assert_eq!(solvers, ["gpu", "cpu", "cpu-1-thread", "cpu-serial"]);
    // One cloth fills one lane of the group's eight at every substep.
    let share = 1.0 / cloth_gpu::sim::cpu::LANES as f64;
    assert_eq!((parallel.lane_occupancy, one.lane_occupancy), (Some(share), Some(share)));
    assert_eq!((gpu.lane_occupancy, cpu.lane_occupancy), (None, None));
    assert_eq!((one.substeps, one.mean_substeps), (gpu.substeps, gpu.mean_substeps));
    // The same scenario stepped three ways: the same work, reported alike.
    assert_eq!(
        (parallel.substeps, parallel.mean_substeps, parallel.settled),
        (gpu.substeps, gpu.mean_substeps, gpu.settled)
    );
    assert_eq!(cpu.substeps, gpu.substeps, "the serial reference reports the GPU's submissions too");
    assert!(!gpu.machine.is_empty() && gpu.machine == cpu.machine);
    assert_eq!(gpu.constraint_kernel.as_deref(), Some(format!("{:?}", Simulator::new(&ctx).kernel).as_str()));
    assert_eq!(cpu.constraint_kernel, None);
    let ratio = cpu.gpu_cpu_ratio.unwrap();
    assert!((ratio - gpu.samples_per_s / cpu.samples_per_s).abs() < 1e-9 * ratio);
    let json = serde_json::to_value(gpu).unwrap();
    for key in [
        "solver",
        "instances",
        "particles",
        "substeps",
        "mean_substeps",
        "wall_s",
        "particle_substeps_per_s",
        "est_gflop_per_s",
        "samples_per_s",
        "ms_per_sample",
        "settled",
        "adapter",
        "machine",
        "constraint_kernel",
    ] {
        assert!(json.get(key).is_some(), "missing {key}");
    }
    assert_eq!(gpu.particles, PARTICLES as u64);
    for r in &rows {
        let want = r.particle_substeps_per_s * cloth_gpu::bench::FLOPS_PER_PARTICLE_SUBSTEP / 1e9;
        assert!((r.est_gflop_per_s - want).abs() <= 1e-9 * want && want > 0.0, "{r:?}");
    }
    // One instance: done at a check, within the last submission of the batch.
    let submit = cloth_gpu::sim::gpu::SUBMIT_STEPS as f64;
    assert!(
        gpu.mean_substeps <= gpu.substeps as f64 && gpu.mean_substeps > gpu.substeps as f64 - submit,
        "{} of {}",
        gpu.mean_substeps,
        gpu.substeps
    );
    assert!(
        (gpu.particle_substeps_per_s - gpu.particles as f64 * gpu.mean_substeps / gpu.wall_s).abs()
            < 1e-6 * gpu.particle_substeps_per_s
    );
}

/// The Rust reference on every core (`--stepper cpu`) gives the GPU's run to the bit: positions,
/// states and the substep count it reports, from flat and from a crumpled start.
#[test]
fn the_parallel_cpu_run_equals_the_gpu_run() {
    let ctx = ctx();
    let cfg = SimConfig::default();
    let (_, params) = cfg.reference_batch(3, 0..3);
    let sim = Simulator::new(&ctx);
    let gpu = sim.run_chunk(&ctx, &cfg, &params, None, None, &mut |_| {}).unwrap();
    let mut heard = 0;
    let cpu = cpu::run_parallel(&cfg, &params, None, None, 2, &mut |p| heard = p.done).unwrap();
    assert_eq!(heard, 3, "progress hears every cloth");
    let gx = gpu.read_positions(&ctx).unwrap();
    assert!(
        gx.iter().flatten().zip(cpu.positions.iter().flatten()).all(|(a, b)| a.to_bits() == b.to_bits()),
        "positions differ: {:e} m",
        max_abs_diff(&gx, &cpu.positions)
    );
    assert_eq!(
        bytemuck::cast_slice::<_, u8>(&gpu.read_states(&ctx).unwrap()),
        bytemuck::cast_slice::<_, u8>(&cpu.states)
    );
    assert_eq!(gpu.substeps, cpu.substeps);
    // From the crumpled cloths, for a limited number of substeps (not all done by then): the same
    // as the serial reference and as the GPU, cloth by cloth.
    let limit = Some(100);
    let g2 = sim.run_chunk(&ctx, &cfg, &params, Some(&gx), limit, &mut |_| {}).unwrap();
    let c2 = cpu::run_parallel(&cfg, &params, Some(&gx), limit, 3, &mut |_| {}).unwrap();
    let mut serial = cpu::CpuBatch::with_positions(params.to_vec(), gx.clone());
    serial.run_to_end(&cfg, 100);
    let bytes = |x: &[[f32; 4]]| bytemuck::cast_slice::<[f32; 4], u8>(x).to_vec();
    assert!(bytes(&serial.positions) == bytes(&c2.positions));
    assert_eq!(bytemuck::cast_slice::<_, u8>(&serial.states), bytemuck::cast_slice::<_, u8>(&c2.states));
    assert_eq!((g2.substeps, c2.substeps), (100, 100));
    let (g2x, g2s) = (g2.read_positions(&ctx).unwrap(), g2.read_states(&ctx).unwrap());
    assert_eq!(g2s.len(), params.len());
    for (k, (g, c)) in g2s.iter().zip(&c2.states).enumerate() {
        let r = k * PARTICLES as usize..(k + 1) * PARTICLES as usize;
        assert!(bytes(&g2x[r.clone()]) == bytes(&c2.positions[r]), "cloth {k}");
        assert_eq!(bytemuck::bytes_of(g), bytemuck::bytes_of(c), "cloth {k}");
    }
}

/// A long push folds the corner over the cloth: through the push, the fold and the settle the GPU
/// must follow the CPU reference's layer tests (the candidates listed at each grid rebuild and kept
/// between them), not only over the first 200 substeps.
#[test]
fn gpu_matches_cpu_reference_through_a_fold_and_the_settle() {
    let ctx = ctx();
    let cfg = SimConfig::default();
    let (pushes, all) = cfg.reference_batch(1, 0..64);
    let k = (0..64).max_by(|&a, &b| pushes[a].distance.total_cmp(&pushes[b].distance)).unwrap();
    let params = vec![all[k]];
    let gpu = Simulator::new(&ctx).run(&ctx, &cfg, &params, &mut |_| {}).unwrap();
    let mut cpu = cpu::CpuBatch::new(params.clone());
    let mut layered = 0;
    cpu.run_to_end_watching(&cfg, cfg.max_substeps(&params), &mut |b| {
        layered = layered.max(b.layer_lists.iter().filter(|l| !l.is_empty()).count())
    });
    assert!(
        layered > 50,
        "the push must fold the cloth onto itself ({layered} particles with layer candidates at most)"
    );
    assert_eq!(gpu.states[0].done_step, cpu.states[0].done_step, "GPU {:?}\nCPU {:?}", gpu.states[0], cpu.states[0]);
    let diff = max_abs_diff(&gpu.positions, &cpu.positions);
    eprintln!(
        "push of {:.1} mm: max |GPU − CPU| at the end {diff:e} m, {layered} particles with layer candidates",
        pushes[k].distance * 1e3
    );
    assert!(diff < TOLERANCE_M, "GPU and CPU differ by {diff} m");
}

/// Rectangular cloths of other sizes (their own cells along x and y, down to 2.8 mm): the GPU
/// gives the Rust reference's run to the bit, each starts flat over its own rectangle, settles at
/// its rest lengths, and its pushed corner follows the push.
#[test]
fn rectangular_cloths_run_like_the_cpu_reference() {
    let ctx = ctx();
    let mut params = Vec::new();
    let mut materials = Vec::new();
    let mut pushes = Vec::new();
    for (size, seed) in [([0.12, 0.075], 4), ([0.07, 0.11], 5)] {
        let cfg = SimConfig { material: cloth::Material { size, ..Default::default() }, ..SimConfig::default() };
        let (p, prm) = cfg.reference_batch(seed, 0..2);
        pushes.extend(p);
        params.extend(prm);
        materials.extend([cfg.material.clone(), cfg.material]);
    }
    let cfg = SimConfig::default();
    for (prm, m) in params.iter().zip(&materials) {
        let x = initial_positions(prm);
        let (xs, ys): (Vec<f32>, Vec<f32>) = x.iter().map(|q| (q[0], q[1])).unzip();
        let span = |v: &[f32]| v.iter().fold(f32::MIN, |a, &b| a.max(b)) - v.iter().fold(f32::MAX, |a, &b| a.min(b));
        assert!((span(&xs) - m.size[0]).abs() < 1e-6 && (span(&ys) - m.size[1]).abs() < 1e-6, "{:?}", m.size);
    }
    let gpu = Simulator::new(&ctx).run(&ctx, &cfg, &params, &mut |_| {}).unwrap();
    let cpu = cpu::run_parallel(&cfg, &params, None, None, 2, &mut |_| {}).unwrap();
    let np = PARTICLES as usize;
    let mut held = 0;
    for (k, m) in materials.iter().enumerate() {
        let (g, c) = (&gpu.positions[k * np..(k + 1) * np], &cpu.positions[k * np..(k + 1) * np]);
        assert!(
            g.iter().flatten().zip(c.iter().flatten()).all(|(a, b)| a.to_bits() == b.to_bits()),
            "cloth {k} {:?}: {:e} m apart",
            m.size,
            max_abs_diff(g, c)
        );
        assert!(
            mesh::max_structural_strain(m, g) < 0.01,
            "cloth {k} {:?}: rest strain {}",
            m.size,
            mesh::max_structural_strain(m, g)
        );
        let e = pushes[k].anchor_end();
        let off = ((g[0][0] - e[0]).powi(2) + (g[0][1] - e[1]).powi(2)).sqrt();
        eprintln!(
            "cloth {k} {:?}: push {:.1} mm, corner ends {:.1} mm from the push's end",
            m.size,
            1e3 * pushes[k].distance,
            1e3 * off
        );
        held += (off < 0.01) as usize;
    }
    assert!(held >= 3, "only {held} of 4 pushed corners ended within 1 cm of the push's end");
}

/// A lifting grasp (`grip_lift`) raises the gripped material mid-drag and lays it down at the
/// end, where the same push pressed keeps it on the table; the GPU follows the CPU reference
/// there, and the paper's press is the same push with a lift of 0.
#[test]
fn a_lifting_grasp_raises_the_material_and_lays_it_down_like_the_cpu_reference() {
    let ctx = ctx();
    let cfg = SimConfig::default();
    let (_, pressed) = cfg.reference_batch(7, 0..2);
    let lift = 0.015;
    let lifted: Vec<InstanceParams> = pressed.iter().map(|p| InstanceParams { grip_lift: lift, ..*p }).collect();
    let top = |x: &[[f32; 4]]| x.iter().map(|q| q[2]).fold(f32::MIN, f32::max);
    let start: Vec<[f32; 4]> = lifted.iter().flat_map(initial_positions).collect();
    // Halfway along the drag: raised on both steppers (the material hangs below the grip by up
    // to its tether reach, a few mm: the push grips a point between particles).
    let halfway = lifted.iter().map(|p| ((p.t_descend + 0.5 * p.t_push) / cfg.dt) as u32).min().unwrap();
    let mid = gpu_matching_cpu_from(&ctx, &cfg, &lifted, &start, halfway);
    let np = PARTICLES as usize;
    for k in 0..lifted.len() {
        let z = top(&mid[k * np..(k + 1) * np]);
        assert!(z > 0.6 * lift && z < lift + 0.005, "cloth {k}: top at {z} m mid-drag");
    }
    // Over the whole motion the gripped material (the particle nearest the grip on the flat
    // cloth) stays pressed to the table, or is lifted; either way it ends laid down.
    for (params, raised) in [(&pressed, false), (&lifted, true)] {
        let grip = |prm: &InstanceParams| {
            (0..PARTICLES).min_by(|&a, &b| dist2(prm, a).total_cmp(&dist2(prm, b))).unwrap() as usize
        };
        let held: Vec<usize> = params.iter().enumerate().map(|(k, prm)| k * np + grip(prm)).collect();
        let mut cpu = cpu::CpuBatch::new(params.clone());
        let mut highest = 0.0f32;
        cpu.run_to_end_watching(&cfg, cfg.max_substeps(params), &mut |b| {
            highest = held.iter().map(|&g| b.positions[g][2]).fold(highest, f32::max)
        });
        assert!(cpu.all_done(), "settles");
        assert_eq!(highest > 0.6 * lift, raised, "gripped material up to {highest} m (lifted: {raised})");
        assert!(highest < lift + 0.005, "{highest}");
        assert!(held.iter().all(|&g| cpu.positions[g][2] < 0.004), "laid down");
    }
}

fn dist2(prm: &InstanceParams, p: u32) -> f32 {
    let [x, y] = cpu::rest_xy(prm, p);
    (x - prm.grip_x).powi(2) + (y - prm.grip_y).powi(2)
}
