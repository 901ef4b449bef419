//! The reference CNN ("Cloth Smoothing Simulation with Vision-to-Motion Skill Model", section 2),
//! exactly: three valid convolutions with ReLU and max-pooling, then four fully connected layers.
//! Input `[n, 3, 256, 256]` in 0..1; output `[n, 4]`: grab u, v and drop u, v divided by the
//! image side.

use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::pool::{MaxPool2d, MaxPool2dConfig};
use burn::nn::{Linear, LinearConfig, Relu};
use burn::prelude::*;
use serde::{Deserialize, Serialize};

/// Which network to build. Only the paper's for now; others may join it, `paper` stays.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum, Default)]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    /// The reference CNN, 3,638,356 parameters.
    #[default]
    Paper,
}

/// The image side the paper's network takes (its 6400-wide first dense layer fixes it).
pub const PAPER_INPUT: usize = 256;

#[derive(Module, Debug)]
pub struct PaperCnn {
    conv1: Conv2d,
    pool1: MaxPool2d,
    conv2: Conv2d,
    pool2: MaxPool2d,
    conv3: Conv2d,
    pool3: MaxPool2d,
    fc1: Linear,
    fc2: Linear,
    fc3: Linear,
    fc4: Linear,
    relu: Relu,
}

impl PaperCnn {
    pub fn new(device: &Device) -> Self {
        Self {
            conv1: Conv2dConfig::new([3, 32], [6, 6]).init(device),
            pool1: MaxPool2dConfig::new([4, 4]).with_strides([4, 4]).init(),
            conv2: Conv2dConfig::new([32, 64], [5, 5]).init(device),
            pool2: MaxPool2dConfig::new([3, 3]).with_strides([3, 3]).init(),
            conv3: Conv2dConfig::new([64, 256], [4, 4]).init(device),
            pool3: MaxPool2dConfig::new([3, 3]).with_strides([3, 3]).init(),
            fc1: LinearConfig::new(256 * 5 * 5, 500).init(device),
            fc2: LinearConfig::new(500, 200).init(device),
            fc3: LinearConfig::new(200, 100).init(device),
            fc4: LinearConfig::new(100, 4).init(device),
            relu: Relu::new(),
        }
    }

    /// The convolutional trunk: `[n, 3, 256, 256]` → `[n, 256, 5, 5]`.
    pub fn features(&self, x: Tensor<4>) -> Tensor<4> {
        let x = self.pool1.forward(self.relu.forward(self.conv1.forward(x)));
        let x = self.pool2.forward(self.relu.forward(self.conv2.forward(x)));
        self.pool3.forward(self.relu.forward(self.conv3.forward(x)))
    }

    pub fn forward(&self, x: Tensor<4>) -> Tensor<2> {
        let x = self.features(x).flatten::<2>(1, 3);
        let x = self.relu.forward(self.fc1.forward(x));
        let x = self.relu.forward(self.fc2.forward(x));
        let x = self.relu.forward(self.fc3.forward(x));
        self.fc4.forward(x)
    }
}

/// Bytes of the largest activation one image makes in a forward pass (conv1's 32 × 251 × 251
/// output), which decides how many images one GPU buffer (binding) can hold.
pub const PAPER_LARGEST_ACTIVATION_BYTES: u64 = 32 * 251 * 251 * 4;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paper_model_has_the_published_shape() {
        let device = Device::flex();
        let m = PaperCnn::new(&device);
        assert_eq!(m.num_params(), 3_638_356);
        let x = Tensor::<4>::zeros([1, 3, 256, 256], &device);
        assert_eq!(m.features(x.clone()).dims(), [1, 256, 5, 5]);
        assert_eq!(m.forward(x).dims(), [1, 4]);
    }
}
