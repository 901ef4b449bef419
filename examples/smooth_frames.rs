//! Frames of one oracle smoothing motion (diagnostic):
//! `cargo run --release --example smooth_frames -- DATA SAMPLE OUT.png`.
use cloth_gpu::dataset::DatasetDir;
use cloth_gpu::eval::smooth::{Policy, Smoother};
use cloth_gpu::eval::coverage::coverage;
use cloth_gpu::plot::tile;
use cloth_gpu::gpu::{AdapterChoice, GpuContext};
use cloth_gpu::plot::Canvas;
use cloth_gpu::render::ClothRenderer;
use cloth_gpu::sim::gpu::Simulator;

fn main() {
    let a: Vec<String> = std::env::args().collect();
    let ctx = GpuContext::new(AdapterChoice::Auto).unwrap();
    let mut test = DatasetDir::open(std::path::Path::new(&a[1])).unwrap();
    let k: usize = a[2].parse().unwrap();
    test.samples = vec![test.samples[k].clone()];
    let sm = Smoother::new(&ctx, &test).unwrap();
    let start = sm.replay().unwrap();
    let m = sm.motions(Policy::Oracle, 0, &start, &mut |_| unreachable!()).unwrap();
    let prm = sm.motion_params(start.cloth(0), m[0]);
    println!("motion {:?}\npress_z {:.2} mm hover {:.2} mm grip ({:.1},{:.1}) mm t_push {:.3}", m[0], 1e3 * prm.press_z, 1e3 * prm.hover_z, 1e3 * prm.grip_x, 1e3 * prm.grip_y, prm.t_push);
    for (p, q) in start.cloth(0).iter().enumerate() {
        let d = ((q[0] - m[0][0]).powi(2) + (q[1] - m[0][1]).powi(2)).sqrt();
        if d < 0.005 {
            let [rx, ry] = cloth_gpu::cloth::rest_xy(p as u32 % 26, p as u32 / 26);
            println!("  particle {p:3} rest ({:6.1},{:6.1}) now ({:6.1},{:6.1},{:5.2}) d {:.1} mm", 1e3 * rx, 1e3 * ry, 1e3 * q[0], 1e3 * q[1], 1e3 * q[2], 1e3 * d);
        }
    }
    let mut render = test.config.render.clone();
    render.size = 192;
    render.supersample = 1;
    let r = ClothRenderer::new(&ctx, &render).unwrap();
    let sim = Simulator::new(&ctx);
    let mut tiles = Vec::new();
    for limit in [1u32, 40, 200, 400, 600, 800, 1000, 1400, 2000, 4000] {
        let run = sim.run_chunk(&ctx, &test.config.sim, &[prm], Some(&start.positions), Some(limit), &mut |_| {}).unwrap();
        let x = run.read_positions(&ctx).unwrap();
        let (c, _) = cloth_gpu::sim::cpu::effector_at(&prm, run.substeps as f32 * test.config.sim.dt);
        println!("step {:5}: coverage {:.3} corner ({:.1},{:.1},{:.1}) eff ({:.1},{:.1},{:.1}) mm", run.substeps, coverage(&x), 1e3 * x[0][0], 1e3 * x[0][1], 1e3 * x[0][2], 1e3 * c.x, 1e3 * c.y, 1e3 * c.z);
        let img = r.render(&ctx, run.positions(), 0..1).unwrap().remove(0);
        tiles.push(Canvas::from_rgb(img, 192, 192));
    }
    tile(&tiles, 5).save(std::path::Path::new(&a[3])).unwrap();
}
