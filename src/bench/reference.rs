//! Figures of the tools a user would otherwise pick, measured outside cloth-gpu
//! (`shared/reference/figures.md`), each with the machine it came from: a ratio against them holds
//! only for a figure measured on that machine in the same hour.

/// Where the peer figures below were measured.
pub const PEER_MACHINE: &str = "2-core x86-64, no GPU, 2026-12-12 (shared/reference/figures.md)";

/// The paper's PyBullet reproduction: seconds per sample (simulation, rendering and writing).
/// 7.33 s on [`PEER_MACHINE`], 7.42 s on an AMD EPYC (Zen 3) on 2026-12-17.
pub const PYBULLET_S_PER_SAMPLE: f64 = 7.4;

/// PyTorch 2.15 on the CPU (2 threads), the paper's CNN on 256² images, img/s on [`PEER_MACHINE`]:
/// (task, batch, img/s).
pub const PYTORCH_CPU: [(&str, usize, f64); 3] = [("train", 10, 29.9), ("train", 64, 34.1), ("infer", 64, 62.8)];

/// PyTorch's img/s for the paper's CNN at `task` ("train" or "infer") and `batch`, where measured.
pub fn pytorch_cpu(task: &str, batch: usize) -> Option<f64> {
    PYTORCH_CPU.iter().find(|(t, b, _)| *t == task && *b == batch).map(|r| r.2)
}
