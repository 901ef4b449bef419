//! What each subcommand calls and prints.

use super::*;
use cloth_gpu::scene::Scene;

impl LearnArgs {
    /// The GPU context (when the backend or the task needs one) and the Burn device.
    fn open(&self, need_gpu: bool) -> anyhow::Result<(Option<GpuContext>, LearnDevice)> {
        let ctx =
            if need_gpu || self.backend != BackendChoice::Flex { Some(GpuContext::new(self.adapter)?) } else { None };
        if let Some(c) = &ctx {
            eprintln!("adapter: {}", c.describe());
        }
        let dev = LearnDevice::new(ctx.as_ref(), self.backend)?;
        eprintln!("learning on Burn {}", dev.name);
        Ok((ctx, dev))
    }
}

impl SimArgs {
    /// The config with this command line's scene choices, and the adapter.
    fn open(&self) -> anyhow::Result<(Config, GpuContext)> {
        let (mut config, ctx) = self.gpu.open()?;
        config.choose_scenes(self.preset, self.shading);
        config.validate()?;
        Ok((config, ctx))
    }
}

pub fn run(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Simulate { instances, seed, first, export_mesh, json, sim } => {
            simulate(instances, seed, first, export_mesh, json, sim)
        }
        Command::Generate {
            instances,
            out,
            seed,
            size,
            supersample,
            batch,
            shard,
            shard_count,
            force,
            outputs,
            pushes,
            sim,
        } => {
            // Before the adapter opens: a scheduler's bad variables write nothing.
            let shard = ShardChoice::resolve(shard, shard_count)?;
            if let Some(s) = shard {
                eprintln!("shard {}/{}", s.k, s.n);
            }
            let (mut config, ctx) = sim.open()?;
            config.pushes = pushes.unwrap_or(config.pushes);
            config.render.size = size.unwrap_or(config.render.size);
            config.render.supersample = supersample.unwrap_or(config.render.supersample);
            config.validate()?;
            let outputs = dataset::outputs::normalise(&outputs)?;
            let spec = GenerateSpec {
                config,
                seed,
                instances,
                shard,
                batch: batch.map(|b| b as usize),
                force,
                stepper: sim.stepper,
                outputs,
            };
            let mut bar = Reporter::new("generating");
            let summary = dataset::generate(&ctx, &spec, &out, &mut |p| bar.update(p));
            bar.finish();
            let s = summary?;
            let t = &s.times;
            println!(
                "{} samples in {} ({} new, {} resumed); {} flagged by health checks (see labels.csv: healthy, health_flags), {} with layers crossing, {} settled; {:.1} s",
                s.samples,
                out.display(),
                s.written,
                s.resumed,
                s.flagged,
                s.crossing,
                s.settled,
                t.total_s
            );
            let threads = cloth_gpu::infra::machine::threads();
            println!(
                "time: simulate {:.1} s (stepped on {}), render {:.1} s, health {:.1} s, encode+write {:.1} s (on {threads} threads), finish {:.1} s",
                t.simulate_s, s.stepper.name(), t.render_s, t.health_s, t.encode_write_s, t.finish_s
            );
            Ok(())
        }
        Command::Merge { out, shards, format, shard_samples } => {
            let opts = dataset::MergeOptions { format, shard_samples: shard_samples as usize };
            let s = dataset::merge(&shards, &out, &opts)?;
            println!("merged {} shards: {} samples in {}", shards.len(), s.samples, out.display());
            Ok(())
        }
        Command::Preview { data, out, count, output } => {
            let n = dataset::preview::contact_sheet(&data, &out, count as usize, output)?;
            println!("{} samples on {}", n, out.display());
            Ok(())
        }
        Command::Train {
            data,
            out,
            epochs,
            lr,
            batch,
            seed,
            patience,
            val_fraction,
            max_train_samples,
            time_limit,
            no_center,
            model,
            size,
            inputs,
            width,
            init,
            no_augment,
            candidate_temperature,
            teach_homes,
            teach_chosen_gains,
            force,
            learn,
        } => {
            let cfg = TrainConfig {
                lr: lr.unwrap_or(model.default_lr()),
                batch: batch as usize,
                max_epochs: epochs as usize,
                patience: patience as usize,
                val_fraction,
                seed,
                max_train_samples: max_train_samples as usize,
                time_limit_s: time_limit,
                center_targets: !no_center,
                model,
                size: size.unwrap_or(if model == ModelKind::Policy { DEFAULT_POLICY_SIZE } else { 0 }),
                inputs,
                width,
                init: init.map(|p| p.display().to_string()),
                augment: model == ModelKind::Policy && !no_augment,
                candidate_temperature,
                teach_homes,
                chosen_gains: teach_chosen_gains,
                ..TrainConfig::default()
            };
            train(data, out, cfg, force, learn)
        }
        Command::Predict { model, image, depth, json, learn } => {
            let mut decoded: Vec<(Vec<u8>, u32)> =
                image.iter().map(|i| dataset::decode_png(i)).collect::<Result<_, _>>()?;
            let size = decoded[0].1;
            if let Some((i, _)) = image.iter().zip(&decoded).find(|(_, d)| d.1 != size) {
                return Err(Error::Config(format!("{} is not {size}×{size} like the first image", i.display())).into());
            }
            if !depth.is_empty() {
                if depth.len() != image.len() {
                    return Err(Error::Config(format!(
                        "{} --depth for {} --image: give one depth image per image",
                        depth.len(),
                        image.len()
                    ))
                    .into());
                }
                for (d, (rgb, _)) in depth.iter().zip(&mut decoded) {
                    let (m, side) = dataset::outputs::read_depth(d)?;
                    if side != size {
                        return Err(
                            Error::Config(format!("{} is not {size}×{size} like the images", d.display())).into()
                        );
                    }
                    *rgb = dataset::outputs::with_height(rgb, &dataset::outputs::height_channel(&m));
                }
            }
            let (_ctx, dev) = learn.open(false)?;
            let p = Predictor::load(&model, &dev)?;
            let refs: Vec<&[u8]> = decoded.iter().map(|d| d.0.as_slice()).collect();
            for d in p.decide(&refs, size)? {
                let y = d.motion_px;
                if json {
                    let row = serde_json::json!({
                        "grab_px": [y[0], y[1]], "drop_px": [y[2], y[3]], "lift_m": d.lift_m,
                        "stop": d.stop, "stop_p": d.stop_p, "gain": d.gain, "size": size,
                    });
                    println!("{row}");
                    continue;
                }
                println!("grab {:.2} {:.2}", y[0], y[1]);
                println!("drop {:.2} {:.2}", y[2], y[3]);
                // Only a policy chooses its grasp and when to stop.
                if p.card.model == ModelKind::Policy {
                    println!("lift_m {}", d.lift_m);
                    println!("stop {}", d.stop);
                    if let Some(g) = d.gain {
                        println!("gain {g:.4}");
                    }
                }
            }
            Ok(())
        }
        Command::Export { model, out, learn } => {
            let (_ctx, dev) = learn.open(false)?;
            let p = Predictor::load(&model, &dev)?;
            p.export_safetensors(&out)?;
            println!("{} ({:?}, {}) -> {}", model.display(), p.card.model, p.card.inputs.name(), out.display());
            Ok(())
        }
        Command::Evaluate { model, data, out, overlays, learn } => {
            let (_ctx, dev) = learn.open(false)?;
            if model.len() > 1 || data.len() > 1 {
                let models = model
                    .iter()
                    .map(|m| eval::table::named(m))
                    .map(|(n, p)| Ok((n, Predictor::load(&p, &dev)?)))
                    .collect::<anyhow::Result<Vec<_>>>()?;
                let sets: Vec<_> = data.iter().map(|d| eval::table::named(d)).collect();
                let rows = eval::table::evaluate_table(&models, &sets, &out, overlays)?;
                print!("{}", eval::table::markdown(&rows));
                println!("table: {}", out.join("table.md").display());
                return Ok(());
            }
            let r = eval::evaluate(
                &Predictor::load(&eval::table::named(&model[0]).1, &dev)?,
                &eval::table::named(&data[0]).1,
                &out,
                overlays,
            )?;
            println!(
                "{} test images; mean error grab {:.2} px ({:.2} mm), drop {:.2} px ({:.2} mm); mean baseline grab {:.2} px, drop {:.2} px",
                r.samples, r.grab.px.mean, r.grab.mm.mean, r.drop.px.mean, r.drop.mm.mean, r.grab.baseline_px.mean, r.drop.baseline_px.mean
            );
            println!("report: {}", out.join("report.md").display());
            Ok(())
        }
        Command::Smooth { model, data, out, steps, count, stepper, policies, learn } => {
            let opts = eval::SmoothOptions { steps: steps as usize, count, stepper, policies };
            opts.order(model.is_some())?;
            let (ctx, dev) = learn.open(true)?;
            let ctx = ctx.expect("smoothing opens the GPU context");
            let p = model.as_deref().map(|m| Predictor::load(m, &dev)).transpose()?;
            let mut bar = Reporter::new("smoothing");
            let r = eval::smooth(&ctx, p.as_ref(), &data, &out, &opts, &mut |x| bar.update(x));
            bar.finish();
            let r = r?;
            println!(
                "{} cloths, {} step(s); {} of them re-rendered identical to the dataset",
                r.samples, r.steps, r.replay_identical
            );
            for p in &r.policies {
                println!("{p}");
            }
            println!("report: {}", out.join("smooth.md").display());
            Ok(())
        }
        Command::Collect { data, model, out, steps, count, label, stepper, force, supervisor_sees, learn } => {
            let (ctx, dev) = learn.open(true)?;
            let ctx = ctx.expect("collecting opens the GPU context");
            let p = model.as_deref().map(|m| Predictor::load(m, &dev)).transpose()?;
            let mut bar = Reporter::new("collecting");
            let r = eval::collect::collect(
                &ctx,
                p.as_ref(),
                &data,
                &out,
                &eval::collect::CollectOptions {
                    steps: steps as usize,
                    count,
                    label,
                    stepper,
                    force,
                    seeing: supervisor_sees,
                },
                &mut |x| bar.update(x),
            );
            bar.finish();
            let r = r?;
            let per_step: Vec<String> = r.per_step.iter().map(usize::to_string).collect();
            println!(
                "{} states of {} cloths rolled out by the {:?}, labelled by the supervisor, in {} (per step: {}); {} of them stops (no candidate helped); {} not written (a stop seen again, or no candidate); {} cloths smoothed at the end; {:.0} s",
                r.states, r.cloths, r.rolled_by, out.display(), per_step.join(", "), r.stops, r.left_alone, r.smoothed, r.seconds
            );
            Ok(())
        }
        Command::Bench { what } => bench_cmd(what),
        Command::Dev { what } => super::dev::run(what),
    }
}

fn simulate(
    instances: u64,
    seed: u64,
    first: u64,
    export: Option<PathBuf>,
    json: bool,
    sim: SimArgs,
) -> anyhow::Result<()> {
    let (config, ctx) = sim.open()?;
    if let Some(dir) = &export {
        // Refuse an unwritable folder before simulating, not after.
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let probe = dir.join(".cloth-gpu-write-test");
        std::fs::write(&probe, b"").map_err(|e| Error::io(dir, e))?;
        let _ = std::fs::remove_file(probe);
    }
    let cfg = &config.sim;
    let stage = Stage::new(&ctx, &config, Render::Off, sim.stepper)?;
    let end = first
        .checked_add(instances)
        .ok_or_else(|| Error::Config(format!("--first {first} plus --instances {instances} is past the last index")))?;
    let ids: Vec<u64> = (first..end).collect();
    let scenes: Vec<Scene> = ids.iter().map(|&id| Scene::draw(&config, seed, id)).collect();
    let mut bar = Reporter::new("simulating");
    let t = Instant::now();
    let limits = cloth_gpu::sim::health::HealthLimits::default();
    let crumpled = cloth_gpu::scene::crumple(&stage, &config, &scenes, &ids, false, &limits, &mut |share, what| {
        bar.update(&cloth_gpu::infra::progress::Progress {
            done: share * instances as f64,
            total: instances,
            detail: what,
        })
    });
    bar.finish();
    let crumpled = crumpled?;
    let wall = t.elapsed().as_secs_f64();
    let out = crumpled.episode;
    let pushes = crumpled.placed.into_iter().map(|p| p.into_iter().last().expect("a push")).collect();
    let summary = SimSummary {
        instances,
        seed,
        first,
        substeps: out.substeps,
        dt: cfg.dt,
        settle_dt: cfg.settle_dt,
        settle_time_max: cfg.settle_time_max,
        wall_s: wall,
        adapter: ctx.describe(),
        stepper: stage.stepper().stepper.name().to_string(),
        pushes,
        healths: crumpled.health,
    };
    if let Some(dir) = &export {
        summary.export_meshes(dir, &out.positions)?;
    }
    if json {
        println!("{}", summary.to_json());
    } else {
        print!("{summary}");
        if let Some(dir) = &export {
            println!("meshes           {instances} OBJ files in {}", dir.display());
        }
    }
    Ok(())
}

/// The side `train --model policy` trains at unless told: 128 px, a quarter of 256²'s pixels, so
/// that training fits 2 cores (the maps are 32×32 cells of 8 px at 256²).
const DEFAULT_POLICY_SIZE: u32 = 128;

fn train(data: Vec<PathBuf>, out: PathBuf, cfg: TrainConfig, force: bool, learn: LearnArgs) -> anyhow::Result<()> {
    cfg.validate()?;
    let (_ctx, dev) = learn.open(false)?;
    // The bar shows the batches of the epoch under way; finished epochs print above it.
    let bar = std::cell::RefCell::new(Reporter::terminal_only("epoch"));
    println!(
        "{:>6} {:>11} {:>11} {:>9} {:>9} {:>8} {:>7}",
        "epoch", "train_loss", "val_loss", "grab_px", "drop_px", "img/s", "time_s"
    );
    let mut report = |m: &cloth_gpu::learn::training::EpochMetrics, best: bool| {
        let line = format!(
            "{:>6} {:>11.4e} {:>11.4e} {:>9.2} {:>9.2} {:>8.2} {:>7.0}{}",
            m.epoch,
            m.train_loss,
            m.val_loss,
            m.val_grab_px,
            m.val_drop_px,
            m.img_per_s,
            m.seconds,
            if best { "  *best" } else { "" }
        );
        bar.borrow_mut().restart();
        bar.borrow().println(&line);
    };
    let mut batches = |done: u64, total: u64| {
        bar.borrow_mut().update(&cloth_gpu::infra::progress::Progress {
            done: done as f64,
            total,
            detail: "batches of this epoch".into(),
        })
    };
    let s = cloth_gpu::learn::training::train(&dev, &data, &out, &cfg, force, &mut report, &mut batches)?;
    bar.borrow().finish();
    if s.resumed_from > 0 {
        println!("resumed after epoch {}", s.resumed_from);
    }
    println!(
        "stopped after {} epochs: {} ({:.0} s of training, {} train / {} validation samples)",
        s.epochs, s.stopped, s.seconds, s.train_samples, s.val_samples
    );
    if let Some(b) = &s.best {
        println!(
            "best epoch {}: validation grab {:.2} px, drop {:.2} px (always predicting the training mean: {:.2} / {:.2} px); model in {}",
            b.epoch,
            b.val_grab_px,
            b.val_drop_px,
            s.baseline_grab_px,
            s.baseline_drop_px,
            out.join("model.bpk").display()
        );
    }
    Ok(())
}

fn bench_cmd(what: BenchWhat) -> anyhow::Result<()> {
    let machine = cloth_gpu::infra::machine::Machine::this().describe();
    match what {
        BenchWhat::Sim { instances, seed, parallel_max, cpu_max, json, gpu } => {
            if instances.is_empty() || instances.contains(&0) {
                return Err(Error::Config("--instances takes positive counts, e.g. 1,100,1000".into()).into());
            }
            let (config, ctx) = gpu.open()?;
            if !json {
                eprintln!("machine: {machine}");
                println!("{}", bench::SimBenchRow::header());
            }
            bench::bench_sim(&ctx, &config.sim, &instances, seed, cpu_max, parallel_max, &mut |r| {
                if json {
                    println!("{}", serde_json::to_string(r).expect("row serialises"));
                } else {
                    println!("{r}");
                }
            })?;
        }
        BenchWhat::Generate { instances, seed, steppers, presets, shadings, json, gpu } => {
            let (config, ctx) = gpu.open()?;
            eprintln!("machine: {machine}");
            let variants: Vec<_> = presets.iter().flat_map(|&p| shadings.iter().map(move |&s| (p, s))).collect();
            let runs = bench::GenerateBench { instances, seed, steppers, variants };
            bench::bench_generate(&ctx, &config, &runs, &mut |r| {
                let text = if json { serde_json::to_string(r) } else { serde_json::to_string_pretty(r) };
                println!("{}", text.expect("row serialises"));
            })?;
        }
        BenchWhat::Png { data, images, rounds, json } => {
            if !json {
                eprintln!("machine: {machine}");
                println!("{}", bench::png::PngBenchRow::header());
            }
            bench::png::bench_png(&data, images, rounds, &mut |r| {
                if json {
                    println!("{}", serde_json::to_string(r).expect("row serialises"));
                } else {
                    println!("{r}");
                }
            })?;
        }
        BenchWhat::Train { models, backends, train_batches, infer_batches, steps, json, adapter } => {
            if steps == 0 || train_batches.contains(&0) || infer_batches.contains(&0) {
                return Err(Error::Config("--steps and batch sizes must be at least 1".into()).into());
            }
            let mut ctx = None;
            for b in backends {
                let dev = match b {
                    BackendChoice::Flex => LearnDevice::new(None, b)?,
                    _ => {
                        if ctx.is_none() {
                            ctx = Some(GpuContext::new(adapter)?);
                        }
                        LearnDevice::new(ctx.as_ref(), b)?
                    }
                };
                let name = match (&ctx, dev.name) {
                    (Some(c), n) if n != "flex" => c.describe(),
                    _ => format!("CPU, {} threads", cloth_gpu::infra::machine::threads()),
                };
                bench::bench_train(&dev, &name, &models, &train_batches, &infer_batches, steps, &mut |r| {
                    if json {
                        println!("{}", serde_json::to_string(r).expect("row serialises"));
                    } else {
                        println!("{r}");
                    }
                })?;
            }
        }
    }
    Ok(())
}
