//! Burn's wgpu backend on the process's own wgpu device (lavapipe here): the hand-over works, a
//! batch larger than one buffer holds is split, and the GPU predicts what the CPU backend predicts
//! with the same weights, for both networks.

mod common;
use cloth_gpu::infra::rng::SplitMix64;
use cloth_gpu::learn::inference::predict_normalised;
use cloth_gpu::learn::model::{ModelKind, Net};
use cloth_gpu::learn::{BackendChoice, LearnDevice};

#[test]
fn wgpu_on_the_shared_device_matches_flex() {
    let ctx = common::ctx();
    let gpu = LearnDevice::new(Some(&ctx), BackendChoice::Wgpu).unwrap();
    let cpu = LearnDevice::new(None, BackendChoice::Flex).unwrap();
    assert_eq!(gpu.name, "wgpu");
    // The same Burn device comes back on a second request (one runtime per process).
    let again = LearnDevice::new(Some(&ctx), BackendChoice::Wgpu).unwrap();
    assert_eq!(format!("{:?}", again.device), format!("{:?}", gpu.device));
    let dir = common::tmp("wgpu");
    std::fs::create_dir_all(&dir).unwrap();
    let mut rng = SplitMix64::new(1);
    let images: Vec<Vec<u8>> =
        (0..5).map(|_| (0..256 * 256 * 3).map(|_| (rng.next_u64() & 0xff) as u8).collect()).collect();
    let refs: Vec<&[u8]> = images.iter().map(|i| i.as_slice()).collect();
    for kind in [ModelKind::Paper, ModelKind::Keypoint] {
        cpu.device.seed(3);
        let path = dir.join(format!("{kind:?}.bpk"));
        let net = Net::new(kind, &cpu.device);
        // Pretend the device holds only 2 images per buffer, so 5 images take 3 passes.
        let small = LearnDevice { max_buffer: 2 * kind.largest_activation_bytes(256, net.width()), ..gpu.clone() };
        assert_eq!(small.images_per_pass(&net, 256), 2);
        net.save_weights(&path).unwrap();
        let on_cpu = Net::load_weights(kind, cloth_gpu::learn::policy::PolicyInputs::Rgb, &path, &cpu.device).unwrap();
        let on_gpu = Net::load_weights(kind, cloth_gpu::learn::policy::PolicyInputs::Rgb, &path, &gpu.device).unwrap();
        let a = predict_normalised(&on_cpu, &refs, 256, &cpu).unwrap();
        let b = predict_normalised(&on_gpu, &refs, 256, &small).unwrap();
        gpu.sync().unwrap();
        assert_eq!(b.len(), 5);
        // The soft-argmax of an untrained network stays near the centre: hold it tighter.
        let tol = if kind == ModelKind::Keypoint { 5e-5 } else { 1e-3 };
        for (p, q) in a.iter().zip(&b) {
            for k in 0..4 {
                assert!((p[k] - q[k]).abs() < tol + tol * p[k].abs(), "{kind:?}: flex {p:?} vs wgpu {q:?}");
            }
        }
    }
    // The device still simulates after Burn used it.
    let sim = cloth_gpu::sim::gpu::Simulator::new(&ctx);
    let cfg = cloth_gpu::sim::SimConfig::default();
    let (_, params) = cfg.reference_batch(1, 0..1);
    let run = sim.run_chunk(&ctx, &cfg, &params, None, Some(16), &mut |_| {}).unwrap();
    assert!(run.read_positions(&ctx).unwrap().iter().all(|p| p[2].is_finite()));
    std::fs::remove_dir_all(&dir).ok();
}
