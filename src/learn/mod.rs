//! Learning the smoothing motion from images with Burn, split as Burn's examples split it:
//! [`data`] (dataset folder → tensors), [`model`] (the reference CNN and our keypoint network), [`training`] (Adam, early
//! stopping, checkpoints, metrics), [`inference`] (a trained run → grab and drop pixels).
//!
//! Two Burn backends: `wgpu`, on the very device that simulates and renders (handed over by
//! [`GpuContext::burn_device`]), and `flex`, Burn's CPU backend.

pub mod data;
pub mod inference;
pub mod model;
pub mod policy;
pub mod training;

use crate::infra::gpu_context::GpuContext;
use crate::Result;
use burn::tensor::Device;
use serde::{Deserialize, Serialize};

/// Which Burn backend trains and predicts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum BackendChoice {
    /// `wgpu` on a hardware GPU; `flex` on a software adapter, where it measured 7× faster than
    /// wgpu on lavapipe (7.4 vs 0.96 img/s training the paper's CNN on 2 cores).
    #[default]
    Auto,
    /// Burn's wgpu backend on the process's own wgpu device.
    Wgpu,
    /// Burn's CPU backend.
    Flex,
}

/// A Burn device ready to learn on, and what bounds one forward pass on it.
#[derive(Clone, Debug)]
pub struct LearnDevice {
    /// The plain (inference) device; [`LearnDevice::autodiff`] gives the training one.
    pub device: Device,
    /// `wgpu` or `flex`.
    pub name: &'static str,
    /// Largest single GPU buffer, bytes (`u64::MAX` on the CPU): bigger batches are split.
    pub max_buffer: u64,
}

impl LearnDevice {
    /// Resolves `choice` (needs the GPU context for `wgpu`, and for `auto` to know the adapter).
    pub fn new(ctx: Option<&GpuContext>, choice: BackendChoice) -> Result<Self> {
        let use_wgpu = match (choice, ctx) {
            (BackendChoice::Flex, _) => false,
            (BackendChoice::Wgpu, _) => true,
            (BackendChoice::Auto, Some(c)) => !c.is_software(),
            (BackendChoice::Auto, None) => false,
        };
        if use_wgpu {
            let ctx = ctx.ok_or_else(|| crate::Error::Device("the wgpu backend needs a GPU context".into()))?;
            let l = &ctx.limits;
            Ok(Self {
                device: ctx.burn_device()?,
                name: "wgpu",
                max_buffer: l.max_storage_buffer_binding_size.min(l.max_buffer_size),
            })
        } else {
            Ok(Self { device: Device::flex(), name: "flex", max_buffer: u64::MAX })
        }
    }

    pub fn autodiff(&self) -> Device {
        self.device.clone().autodiff()
    }

    /// How many `size`-pixel images one forward (or forward and backward) pass of `net` may
    /// hold so that its largest activation fits one buffer.
    pub fn images_per_pass(&self, net: &model::Net, size: u32) -> usize {
        let bytes = net.kind().largest_activation_bytes(size, net.width());
        (self.max_buffer / bytes.max(1)).clamp(1, 1 << 20) as usize
    }

    /// Waits for queued Burn work, so our own queue work can read what Burn wrote.
    pub fn sync(&self) -> Result<()> {
        self.device.sync().map_err(|e| crate::Error::Device(format!("Burn: {e:?}")))
    }
}
