//! The command line as a user meets it: clear errors, exit codes, exported meshes.

mod common;
use std::process::Command;

fn cloth_gpu() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cloth-gpu"))
}

/// The lines of a run's stderr that report an error (the CLI writes each as `error: ...`).
fn error_lines(stderr: &str) -> Vec<&str> {
    stderr.lines().filter(|l| l.starts_with("error")).collect()
}

#[test]
fn zero_instances_is_a_usage_error() {
    let out = cloth_gpu().args(["simulate", "--instances", "0"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("instances"), "{err}");
}

#[test]
fn missing_adapter_is_one_clear_error_line() {
    let out = cloth_gpu()
        .args(["simulate", "--instances", "1"])
        .env("WGPU_ADAPTER_NAME", "no-such-adapter-anywhere")
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    let lines = error_lines(&err);
    assert_eq!(lines.len(), 1, "{err}");
    assert!(lines[0].contains("mesa-vulkan-drivers"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn unknown_config_key_is_refused() {
    let dir = common::tmp("cli");
    std::fs::create_dir_all(&dir).unwrap();
    let cfg = dir.join("bad.toml");
    std::fs::write(&cfg, "dt = 0.001\nstifness = 3\n").unwrap();
    let out = cloth_gpu().args(["simulate", "--instances", "1", "--config"]).arg(&cfg).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("stifness"));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn simulate_exports_one_mesh_per_instance() {
    let dir = common::tmp("mesh");
    let out = cloth_gpu()
        .args(["simulate", "--instances", "3", "--seed", "9", "--json", "--export-mesh"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["instances"], 3);
    let objs: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.path().extension().is_some_and(|x| x == "obj"))
        .collect();
    assert_eq!(objs.len(), 3);
    let text = std::fs::read_to_string(objs[0].path()).unwrap();
    assert_eq!(text.lines().filter(|l| l.starts_with("v ")).count(), 676);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn generate_refuses_bad_input_with_exit_code_2_and_writes_nothing() {
    let dir = common::tmp("badgen");
    let cases: Vec<Vec<String>> = vec![
        vec!["--instances".into(), "0".into()],
        vec!["--instances".into(), "-3".into()],
        vec!["--instances".into(), "many".into()],
        vec!["--instances".into(), "4".into(), "--shard".into(), "3/2".into()],
        vec!["--instances".into(), "4".into(), "--size".into(), "9".into()],
    ];
    for args in cases {
        let out = cloth_gpu().arg("generate").args(&args).arg("--out").arg(&dir).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", String::from_utf8_lossy(&out.stderr));
        assert!(!dir.exists(), "{args:?} wrote {}", dir.display());
    }
    let out = cloth_gpu()
        .args(["generate", "--instances", "2", "--out", "/proc/cloth-gpu-cannot-write-here"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(error_lines(&err).len(), 1, "{err}");
}

/// A file that cannot be read: one `error:` line naming it, the system's reason said once (not
/// again as the error's cause), exit code 2.
#[test]
fn an_unreadable_input_is_named_with_its_reason_once() {
    let missing = common::tmp("no-such-image").join("000000.png");
    let reason = std::fs::read(&missing).unwrap_err().to_string();
    let policy = common::shipped("policy-paper");
    let out = cloth_gpu()
        .args(["predict", "--backend", "flex", "--model"])
        .arg(&policy)
        .arg("--image")
        .arg(&missing)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    let lines = error_lines(&err);
    assert_eq!(lines.len(), 1, "{err}");
    assert!(lines[0].contains(&missing.display().to_string()), "{err}");
    assert_eq!(lines[0].matches(&reason).count(), 1, "{err}");
}

/// A bad `[randomize]` range, a cloth size out of range or wider than the camera sees, an unknown
/// pattern or preset, a push count outside 1..=4: one `error:` line naming the key, exit code 2, nothing written.
#[test]
fn bad_scene_settings_name_their_key_and_write_nothing() {
    let dir = common::tmp("badscene");
    let cfg = common::tmp("badscene-config");
    std::fs::create_dir_all(&cfg).unwrap();
    let cases = [
        ("[randomize]\ncamera_tilt_deg = [30.0, 20.0]", "randomize.camera_tilt_deg"),
        ("[randomize]\npush_distance = [-0.02, 0.05]", "randomize.push_distance"),
        ("[randomize]\nview_width = [0.08, 0.2]", "randomize.view_width"),
        ("[randomize]\npatterns = [\"stripes\", \"zigzag\"]", "randomize.patterns"),
        ("[render.camera]\nview_width = 0.09", "render.camera.view_width"),
        ("[randomize]\ncloth_width = [0.12, 0.09]", "randomize.cloth_width"),
        ("[randomize]\ncloth_height = [0.05, 0.1]", "randomize.cloth_height"),
        ("[randomize]\ncloth_width = [0.1, 0.125]\nview_width = [0.145, 0.2]", "randomize.view_width"),
        ("[material]\nsize = [-0.1, 0.1]", "material.size"),
        ("[material]\nsize = [0.13, 0.1]", "material.size"),
        ("preset = \"glossy\"", "preset"),
        ("pushes = 0", "pushes"),
        ("pushes = 9", "pushes"),
    ];
    for (text, key) in cases {
        let path = cfg.join("c.toml");
        std::fs::write(&path, text).unwrap();
        let out = cloth_gpu()
            .args(["generate", "--instances", "2", "--preset", "random"])
            .arg("--config")
            .arg(&path)
            .arg("--out")
            .arg(&dir)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{text}: {err}");
        let errors = error_lines(&err);
        assert!(errors.len() == 1 && errors[0].contains(key), "{text}: {err}");
        assert!(!dir.exists(), "{text} wrote {}", dir.display());
    }
    // The paper preset's camera sees 13.3 cm: a 12 cm cloth with its margin does not fit.
    let path = cfg.join("c.toml");
    std::fs::write(&path, "[material]\nsize = [0.12, 0.12]").unwrap();
    let out = cloth_gpu()
        .args(["generate", "--instances", "2"])
        .arg("--config")
        .arg(&path)
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.code() == Some(2) && err.contains("render.camera.view_width") && err.contains("would not see"),
        "{err}"
    );
    assert!(!dir.exists());
    let out = cloth_gpu()
        .args(["generate", "--instances", "2", "--preset", "fancy"])
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--preset"));
    let out = cloth_gpu()
        .args(["generate", "--instances", "2", "--outputs", "depth,mask"])
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("include rgb"));
    let out =
        cloth_gpu().args(["generate", "--instances", "2", "--pushes", "5"]).arg("--out").arg(&dir).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--pushes"));
    assert!(!dir.exists());
    std::fs::remove_dir_all(cfg).unwrap();
}

/// `--stepper auto` on a software adapter measures once per machine and build, then reuses the
/// choice (from `$XDG_CACHE_HOME/cloth-gpu/stepper.json`).
#[test]
fn the_auto_stepper_is_measured_once_and_remembered() {
    let cache = common::tmp("stepper-cache");
    let run = || {
        cloth_gpu()
            .args(["simulate", "--instances", "2", "--json"])
            .env("XDG_CACHE_HOME", &cache)
            .env("RUST_LOG", "cloth_gpu=info")
            .output()
            .unwrap()
    };
    let first = run();
    assert!(first.status.success(), "{}", String::from_utf8_lossy(&first.stderr));
    let remembered: serde_json::Value =
        serde_json::from_slice(&std::fs::read(cache.join("cloth-gpu/stepper.json")).unwrap()).unwrap();
    let entry = remembered.as_object().unwrap().values().next().unwrap().clone();
    let stepper = entry["stepper"].as_str().unwrap().to_string();
    assert!(stepper == "cpu" || stepper == "gpu", "{entry}");
    let second = run();
    let log = String::from_utf8_lossy(&second.stderr);
    assert!(log.contains("measured before on this machine"), "{log}");
    let summary: serde_json::Value = serde_json::from_slice(&second.stdout).unwrap();
    assert_eq!(summary["stepper"], stepper.as_str());
    std::fs::remove_dir_all(cache).unwrap();
}

/// Shards made here merge where no adapter can be opened, and the merged manifest says where each
/// shard was made (its adapter and CPU), not where it was merged.
#[test]
fn merge_needs_no_adapter_and_keeps_where_the_shards_were_made() {
    let base = common::tmp("merge-cli");
    for k in 0..2 {
        let shard = format!("{k}/2");
        let out = cloth_gpu()
            .args([
                "generate",
                "--instances",
                "3",
                "--size",
                "32",
                "--supersample",
                "1",
                "--stepper",
                "cpu",
                "--shard",
                &shard,
                "--out",
            ])
            .arg(base.join(format!("s{k}")))
            .output()
            .unwrap();
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    }
    let out = cloth_gpu()
        .args(["merge", "--out"])
        .arg(base.join("all"))
        .arg(base.join("s0"))
        .arg(base.join("s1"))
        .env("WGPU_ADAPTER_NAME", "no-such-adapter-anywhere")
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(base.join("all/manifest.json")).unwrap()).unwrap();
    assert_eq!(m["samples"], 3);
    let made = m["made_on"].as_array().unwrap();
    assert_eq!(made.len(), 2);
    for s in made {
        assert!(
            s["made_on"]["adapter"].as_str().is_some_and(|a| !a.is_empty())
                && s["made_on"]["machine"]["cores"].as_u64() > Some(0),
            "{s}"
        );
    }
    std::fs::remove_dir_all(base).unwrap();
}

#[test]
fn generate_then_preview_make_a_dataset_and_a_contact_sheet() {
    let dir = common::tmp("gen");
    let out = cloth_gpu()
        .args(["generate", "--instances", "4", "--size", "64", "--seed", "5", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let labels = std::fs::read_to_string(dir.join("labels.csv")).unwrap();
    assert_eq!(labels.lines().count(), 5);
    let manifest: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(manifest["samples"], 4);
    assert_eq!(manifest["files_sha256"].as_object().unwrap().len(), 5);
    let sheet = dir.join("sheet.png");
    let out = cloth_gpu().arg("preview").arg(&dir).arg("--out").arg(&sheet).args(["--count", "4"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let bytes = std::fs::read(&sheet).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_killed_generate_rerun_with_the_same_command_gives_the_uninterrupted_files() {
    let base = common::tmp("kill");
    let (whole, killed) = (base.join("whole"), base.join("killed"));
    let args =
        ["generate", "--instances", "24", "--size", "48", "--supersample", "1", "--batch", "4", "--seed", "3", "--out"];
    let ok = cloth_gpu().args(args).arg(&whole).output().unwrap();
    assert!(ok.status.success(), "{}", String::from_utf8_lossy(&ok.stderr));
    // Kill it part-way (where exactly does not matter: any moment must be recoverable).
    let mut child = cloth_gpu()
        .args(args)
        .arg(&killed)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(1500));
    let _ = child.kill();
    let _ = child.wait();
    let rerun = cloth_gpu().args(args).arg(&killed).output().unwrap();
    assert!(rerun.status.success(), "{}", String::from_utf8_lossy(&rerun.stderr));
    for name in ["labels.csv", "manifest.json"] {
        assert_eq!(
            std::fs::read(whole.join(name)).unwrap(),
            std::fs::read(killed.join(name)).unwrap(),
            "{name} differs"
        );
    }
    let count = std::fs::read_dir(killed.join("images"))
        .unwrap()
        .filter(|e| e.as_ref().unwrap().path().extension().is_some_and(|x| x == "png"))
        .count();
    assert_eq!(count, 24, "stray or missing images");
    std::fs::remove_dir_all(base).unwrap();
}

#[test]
fn learning_commands_explain_bad_input() {
    let dir = common::tmp("cli-learn");
    let run = dir.join("run");
    // No dataset: the missing file is named, exit 2, no run folder content beyond nothing.
    let out = cloth_gpu()
        .args(["train", "--backend", "flex", "--data"])
        .arg(dir.join("nowhere"))
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("manifest.json") && !err.contains("panicked"), "{err}");
    assert!(!run.join("train.json").exists(), "nothing written for a failed start");
    let out = cloth_gpu().args(["train", "--backend", "flex", "--lr", "-1"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let out = cloth_gpu()
        .args(["predict", "--backend", "flex", "--model"])
        .arg(&run)
        .arg("--image")
        .arg(dir.join("x.png"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("x.png"));
    std::fs::remove_dir_all(dir).ok();
}

/// The shipped paper policy sees rgb and depth: `predict` hands it each image's depth PNG and
/// answers per image; without them, with too few, or with an rgb image as depth, it refuses
/// clearly (exit 2).
#[test]
fn predict_gives_a_depth_policy_the_depth_images() {
    let dir = common::tmp("cli-predict-depth");
    let data = dir.join("d");
    let gen = cloth_gpu()
        .args(["generate", "--instances", "2", "--size", "64", "--outputs", "rgb,depth", "--stepper", "cpu", "--out"])
        .arg(&data)
        .output()
        .unwrap();
    assert!(gen.status.success(), "{}", String::from_utf8_lossy(&gen.stderr));
    let policy = common::shipped("policy-paper");
    let predict = |depth: &[&str], rgb_as_depth: bool| {
        let mut c = cloth_gpu();
        c.args(["predict", "--backend", "flex", "--json", "--model"]).arg(&policy);
        for id in ["000000", "000001"] {
            c.arg("--image").arg(data.join(format!("images/{id}.png")));
        }
        for id in depth {
            let folder = if rgb_as_depth { "images" } else { "depth" };
            c.arg("--depth").arg(data.join(format!("{folder}/{id}.png")));
        }
        c.output().unwrap()
    };
    let out = predict(&["000000", "000001"], false);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rows: Vec<serde_json::Value> =
        String::from_utf8_lossy(&out.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(rows.len(), 2);
    assert!(rows.iter().all(|r| r["grab_px"][0].as_f64().is_some_and(|u| (0.0..64.0).contains(&u))), "{rows:?}");
    for (depth, rgb_as_depth, says) in [
        (&[][..], false, "--depth"),
        (&["000000"][..], false, "one depth image per image"),
        (&["000000", "000001"][..], true, "not a depth image"),
    ] {
        let out = predict(depth, rgb_as_depth);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(err.contains(says) && !err.contains("panicked"), "{err}");
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_killed_training_rerun_with_the_same_command_continues_to_the_same_run() {
    let base = common::tmp("kill-train");
    let data = base.join("data");
    common::synthetic_dataset(&data, 12, 11);
    let train = |out: &std::path::Path| {
        let mut c = cloth_gpu();
        c.args(["train", "--backend", "flex", "--epochs", "4", "--batch", "4", "--val-fraction", "0.25", "--data"])
            .arg(&data)
            .arg("--out")
            .arg(out);
        c
    };
    let whole = base.join("whole");
    assert!(train(&whole).output().unwrap().status.success());
    // Kill as soon as the first epoch's checkpoint is in place, mid-way through the next epoch.
    let killed = base.join("killed");
    let mut child =
        train(&killed).stdout(std::process::Stdio::null()).stderr(std::process::Stdio::null()).spawn().unwrap();
    let t = std::time::Instant::now();
    while !killed.join("checkpoint/state.json").exists() && t.elapsed().as_secs() < 120 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    let _ = child.kill();
    let _ = child.wait();
    let out = train(&killed).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let resumed: usize = stdout
        .lines()
        .find_map(|l| l.strip_prefix("resumed after epoch "))
        .and_then(|n| n.trim().parse().ok())
        .expect("the rerun resumed");
    assert!((1..4).contains(&resumed), "killed mid-run, not after it: resumed after epoch {resumed}");
    // The same epochs with the same losses and errors (timings differ).
    let rows = |d: &std::path::Path| {
        std::fs::read_to_string(d.join("metrics.csv"))
            .unwrap()
            .lines()
            .map(|l| l.split(',').take(5).collect::<Vec<_>>().join(","))
            .collect::<Vec<_>>()
    };
    assert_eq!(rows(&killed), rows(&whole));
    assert_eq!(rows(&whole).len(), 5);
    assert!(std::fs::read(killed.join("model.json")).is_ok_and(|b| !b.is_empty()), "the best model is saved");
    std::fs::remove_dir_all(base).ok();
}

#[test]
fn bench_sim_json_lines_read_back_as_rows() {
    let out = cloth_gpu()
        .args(["bench", "sim", "--instances", "2", "--parallel-max", "2", "--cpu-max", "0", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let rows: Vec<cloth_gpu::bench::SimBenchRow> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter(|l| l.starts_with('{'))
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    let solvers: Vec<&str> = rows.iter().map(|r| r.solver.as_str()).collect();
    assert_eq!(solvers, ["gpu", "cpu"], "one row per solver");
    for r in &rows {
        assert_eq!((r.instances, r.particles), (2, 2 * cloth_gpu::cloth::PARTICLES as u64));
        assert!(r.mean_substeps > 0.0 && r.samples_per_s > 0.0 && r.wall_s > 0.0, "{r:?}");
        assert_eq!(
            serde_json::from_str::<cloth_gpu::bench::SimBenchRow>(&serde_json::to_string(r).unwrap()).unwrap(),
            *r
        );
    }
    assert!(rows[1].gpu_cpu_ratio.is_some(), "the CPU row compares itself with the GPU's");
}

/// `--shard env`: a scheduler's missing, non-numeric or inconsistent variables are one `error:`
/// line naming the variable, exit 2, nothing written; a Kubernetes index makes the bytes
/// `--shard K/N` makes.
#[test]
fn a_shard_from_the_scheduler_is_the_shard_its_numbers_name() {
    let dir = common::tmp("envshard");
    // (the scheduler's variables, more arguments, what the error names)
    type Case<'a> = (&'a [(&'a str, &'a str)], &'a [&'a str], &'a str);
    let cases: [Case; 4] = [
        (&[], &[], "SLURM_ARRAY_TASK_ID"),
        (&[("SLURM_ARRAY_TASK_ID", "one"), ("SLURM_ARRAY_TASK_COUNT", "4")], &[], "SLURM_ARRAY_TASK_ID=\"one\""),
        (&[("JOB_COMPLETION_INDEX", "1")], &[], "--shard-count"),
        (&[("JOB_COMPLETION_INDEX", "4")], &["--shard-count", "4"], "4/4"),
    ];
    for (vars, extra, named) in cases {
        let mut cmd = cloth_gpu();
        cmd.args(["generate", "--instances", "4", "--shard", "env"]).args(extra).arg("--out").arg(&dir);
        for var in [
            "SLURM_ARRAY_TASK_ID",
            "SLURM_ARRAY_TASK_COUNT",
            "SLURM_ARRAY_TASK_MIN",
            "SLURM_ARRAY_TASK_MAX",
            "JOB_COMPLETION_INDEX",
        ] {
            cmd.env_remove(var);
        }
        let out = cmd.envs(vars.iter().copied()).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{vars:?}: {err}");
        let lines = error_lines(&err);
        assert!(lines.len() == 1 && lines[0].contains(named), "{vars:?}: {err}");
        assert!(!dir.exists(), "{vars:?} wrote {}", dir.display());
    }
    let small = ["--instances", "5", "--size", "16", "--supersample", "1", "--stepper", "cpu"];
    let (env, fixed) = (common::tmp("envshard-env"), common::tmp("envshard-fixed"));
    let run = |cmd: &mut Command| assert!(cmd.output().unwrap().status.success());
    run(cloth_gpu()
        .arg("generate")
        .args(small)
        .args(["--shard", "env", "--shard-count", "2"])
        .arg("--out")
        .arg(&env)
        .env("JOB_COMPLETION_INDEX", "1"));
    run(cloth_gpu().arg("generate").args(small).args(["--shard", "1/2"]).arg("--out").arg(&fixed));
    for name in ["labels.csv", "images/000001.png", "images/000003.png"] {
        assert_eq!(std::fs::read(env.join(name)).unwrap(), std::fs::read(fixed.join(name)).unwrap(), "{name}");
    }
    assert!(!env.join("images/000000.png").exists(), "shard 1/2 holds the odd ids only");
    std::fs::remove_dir_all(env).unwrap();
    std::fs::remove_dir_all(fixed).unwrap();
}
