//! An atlas of tiles, one cloth per tile: its render target (multisampled or not), depth buffer
//! and read-back buffer.

/// The depth buffer of every atlas and of the shadow map.
pub(super) const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// An atlas of tiles: its texture(s) and read-back buffer.
pub(super) struct Atlas {
    pub(super) target: wgpu::TextureView,
    pub(super) resolve: Option<wgpu::TextureView>,
    pub(super) depth: wgpu::TextureView,
    pub(super) texture: wgpu::Texture,
    pub(super) readback: wgpu::Buffer,
    pub(super) padded_row: u32,
    pub(super) side: u32,
}

impl Atlas {
    pub(super) fn new(
        dev: &wgpu::Device,
        label: &str,
        side: u32,
        samples: u32,
        format: wgpu::TextureFormat,
        texel: u32,
    ) -> Self {
        let extent = wgpu::Extent3d { width: side, height: side, depth_or_array_layers: 1 };
        let texture = |label: String, samples: u32, format: wgpu::TextureFormat, usage: wgpu::TextureUsages| {
            dev.create_texture(&wgpu::TextureDescriptor {
                label: Some(&label),
                size: extent,
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let copy = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC;
        let resolved = texture(label.to_string(), 1, format, copy);
        let target = if samples > 1 {
            texture(format!("{label} (MSAA)"), samples, format, wgpu::TextureUsages::RENDER_ATTACHMENT)
                .create_view(&Default::default())
        } else {
            resolved.create_view(&Default::default())
        };
        let resolve = (samples > 1).then(|| resolved.create_view(&Default::default()));
        let depth = texture(format!("{label} depth"), samples, DEPTH_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT)
            .create_view(&Default::default());
        let padded_row =
            (side * texel).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some(&format!("{label} read-back")),
            size: padded_row as u64 * side as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });
        Self { target, resolve, depth, texture: resolved, readback, padded_row, side }
    }

    pub(super) fn copy_out(&self, enc: &mut wgpu::CommandEncoder) {
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: None,
                },
            },
            wgpu::Extent3d { width: self.side, height: self.side, depth_or_array_layers: 1 },
        );
    }
}
