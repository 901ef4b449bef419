//! The command line as a user meets it: clear errors, exit codes, exported meshes.

use std::process::Command;

fn cloth_gpu() -> Command {
    Command::new(env!("CARGO_BIN_EXE_cloth-gpu"))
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
    let out = cloth_gpu().args(["simulate", "--instances", "1"]).env("WGPU_ADAPTER_NAME", "no-such-adapter-anywhere").output().unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    let lines: Vec<&str> = err.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(lines.len(), 1, "{err}");
    assert!(lines[0].contains("mesa-vulkan-drivers"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn unknown_config_key_is_refused() {
    let dir = std::env::temp_dir().join(format!("cloth-gpu-cli-{}", std::process::id()));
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
    let dir = std::env::temp_dir().join(format!("cloth-gpu-mesh-{}", std::process::id()));
    let out = cloth_gpu().args(["simulate", "--instances", "3", "--seed", "9", "--json", "--export-mesh"]).arg(&dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(summary["instances"], 3);
    let objs: Vec<_> = std::fs::read_dir(&dir).unwrap().filter_map(|e| e.ok()).filter(|e| e.path().extension().is_some_and(|x| x == "obj")).collect();
    assert_eq!(objs.len(), 3);
    let text = std::fs::read_to_string(objs[0].path()).unwrap();
    assert_eq!(text.lines().filter(|l| l.starts_with("v ")).count(), 676);
    std::fs::remove_dir_all(dir).unwrap();
}
