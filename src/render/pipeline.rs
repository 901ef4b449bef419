//! The cloth render pipeline: an MSAA atlas of tiles, one cloth per tile, drawn from a vertex
//! buffer that is the simulator's position buffer; one read-back per atlas; supersampled tiles are
//! box-filtered down on the CPU.

use super::Camera;
use crate::cloth::{self, PARTICLES};
use crate::gpu::GpuContext;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use wgpu::util::DeviceExt;

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
const MSAA: u32 = 4;

/// How images are made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderSettings {
    /// Side of the saved image, px.
    pub size: u32,
    /// Each image is drawn at `size × supersample` and box-filtered down (the reference captured
    /// 1000² and downsampled to 256²; on top of this every draw uses 4× MSAA).
    pub supersample: u32,
    /// Table colour, linear RGB 0..1.
    pub table_colour: [f32; 3],
    /// Cloth colour, linear RGB 0..1.
    pub cloth_colour: [f32; 3],
    /// Direction towards the light (normalised on use).
    pub light_direction: [f32; 3],
    /// Share of ambient light, 0..1.
    pub ambient: f32,
    /// Brightening per metre above the table (a flap on the cloth is a little brighter).
    pub height_tint: f32,
    pub camera: Camera,
}

impl Default for RenderSettings {
    fn default() -> Self {
        Self {
            size: 256,
            supersample: 2,
            table_colour: [0.30, 0.32, 0.36],
            cloth_colour: [0.92, 0.88, 0.80],
            light_direction: [-0.45, 0.35, 1.0],
            ambient: 0.25,
            height_tint: 40.0,
            camera: Camera::default(),
        }
    }
}

impl RenderSettings {
    pub fn validate(&self) -> Result<()> {
        let bad = |w: &str| Err(Error::InvalidParameter(w.to_string()));
        if !(16..=4096).contains(&self.size) {
            return bad("image size must be within 16..4096 px");
        }
        if !(1..=8).contains(&self.supersample) || self.size * self.supersample > 8192 {
            return bad("supersample must be within 1..8 and size × supersample at most 8192");
        }
        let all = self.table_colour.iter().chain(&self.cloth_colour).chain(&self.light_direction);
        if all.clone().any(|c| !c.is_finite()) || !(0.0..=1.0).contains(&self.ambient) || !self.height_tint.is_finite() {
            return bad("render colours, light and ambient must be finite (ambient within 0..1)");
        }
        if self.light_direction.iter().all(|c| *c == 0.0) {
            return bad("light_direction must not be zero");
        }
        self.camera.validate()
    }

    /// Side of one rendered tile before downsampling, px.
    pub fn tile(&self) -> u32 {
        self.size * self.supersample
    }
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct FrameUniform {
    view_proj: [[f32; 4]; 4],
    light: [f32; 4],
    cloth_colour: [f32; 4],
}

/// Renders cloths into RGB8 images.
pub struct ClothRenderer {
    pipeline: wgpu::RenderPipeline,
    bind_group: wgpu::BindGroup,
    indices: wgpu::Buffer,
    index_count: u32,
    settings: RenderSettings,
    /// Tiles per atlas row; an atlas holds `per_row²` cloths.
    pub per_row: u32,
    atlas_msaa: wgpu::TextureView,
    atlas_resolve: wgpu::TextureView,
    depth: wgpu::TextureView,
    atlas: wgpu::Texture,
    readback: wgpu::Buffer,
    padded_row: u32,
}

impl ClothRenderer {
    pub fn new(ctx: &GpuContext, settings: &RenderSettings) -> Result<Self> {
        settings.validate()?;
        let dev = &ctx.device;
        let tile = settings.tile();
        let max_side = ctx.limits.max_texture_dimension_2d.min(4096).max(tile);
        if tile > ctx.limits.max_texture_dimension_2d {
            return Err(Error::InvalidParameter(format!(
                "a {tile}² tile exceeds this adapter's {} px texture limit; lower --size or the supersampling",
                ctx.limits.max_texture_dimension_2d
            )));
        }
        // An atlas of per_row² tiles, capped so its MSAA colour and depth stay within ~256 MiB each.
        let mut per_row = (max_side / tile).max(1);
        while per_row > 1 && (per_row * tile) as u64 * (per_row * tile) as u64 * 4 * MSAA as u64 > 256 << 20 {
            per_row -= 1;
        }
        let side = per_row * tile;
        let extent = wgpu::Extent3d { width: side, height: side, depth_or_array_layers: 1 };
        let texture = |label: &str, samples: u32, format: wgpu::TextureFormat, usage: wgpu::TextureUsages| {
            dev.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: extent,
                mip_level_count: 1,
                sample_count: samples,
                dimension: wgpu::TextureDimension::D2,
                format,
                usage,
                view_formats: &[],
            })
        };
        let atlas_msaa = texture("atlas (MSAA)", MSAA, COLOR_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT);
        let atlas = texture("atlas", 1, COLOR_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC);
        let depth = texture("atlas depth", MSAA, DEPTH_FORMAT, wgpu::TextureUsages::RENDER_ATTACHMENT);
        let padded_row = (side * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("atlas read-back"),
            size: padded_row as u64 * side as u64,
            usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
            mapped_at_creation: false,
        });

        let l = glam::Vec3::from(settings.light_direction).normalize();
        let c = settings.cloth_colour;
        let frame = FrameUniform {
            view_proj: settings.camera.view_proj().to_cols_array_2d(),
            light: [l.x, l.y, l.z, settings.ambient],
            cloth_colour: [c[0], c[1], c[2], settings.height_tint],
        };
        let uniform = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("render frame"),
            contents: bytemuck::bytes_of(&frame),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("render layout"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer { ty: wgpu::BufferBindingType::Uniform, has_dynamic_offset: false, min_binding_size: None },
                count: None,
            }],
        });
        let bind_group = dev.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("render bind group"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() }],
        });
        let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("cloth.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("cloth.wgsl").into()),
        });
        let pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor { label: Some("render"), bind_group_layouts: &[Some(&layout)], immediate_size: 0 });
        let vertex_layout = wgpu::VertexBufferLayout {
            array_stride: 16,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &[wgpu::VertexAttribute { format: wgpu::VertexFormat::Float32x4, offset: 0, shader_location: 0 }],
        };
        let pipeline = dev.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("cloth render"),
            layout: Some(&pl),
            vertex: wgpu::VertexState { module: &module, entry_point: Some("vs_main"), compilation_options: Default::default(), buffers: &[Some(vertex_layout)] },
            primitive: wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample: wgpu::MultisampleState { count: MSAA, ..Default::default() },
            fragment: Some(wgpu::FragmentState {
                module: &module,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState { format: COLOR_FORMAT, blend: None, write_mask: wgpu::ColorWrites::ALL })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let tris: Vec<u32> = cloth::triangles().into_iter().flatten().collect();
        let indices = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some("cloth triangles"), contents: bytemuck::cast_slice(&tris), usage: wgpu::BufferUsages::INDEX });
        Ok(Self {
            pipeline,
            bind_group,
            indices,
            index_count: tris.len() as u32,
            settings: settings.clone(),
            per_row,
            atlas_msaa: atlas_msaa.create_view(&Default::default()),
            atlas_resolve: atlas.create_view(&Default::default()),
            depth: depth.create_view(&Default::default()),
            atlas,
            readback,
            padded_row,
        })
    }

    pub fn settings(&self) -> &RenderSettings {
        &self.settings
    }

    /// Cloths one atlas pass holds.
    pub fn per_atlas(&self) -> usize {
        (self.per_row * self.per_row) as usize
    }

    /// Renders instances `range` of `positions` (a simulator position buffer, `PARTICLES` vertices
    /// per instance) and returns one RGB8 image (`size²·3` bytes) per instance, in order. Instance
    /// `k` goes to atlas slot `k mod per_atlas`.
    pub fn render(&self, ctx: &GpuContext, positions: &wgpu::Buffer, range: std::ops::Range<usize>) -> Result<Vec<Vec<u8>>> {
        let items: Vec<(usize, u64)> = range.map(|k| (k, k as u64)).collect();
        self.render_ids(ctx, positions, &items)
    }

    /// Renders `(instance, id)` pairs: instance `instance` of `positions` is drawn in the atlas slot
    /// `id mod per_atlas`. A cloth's pixels depend on its slot (the viewport offset changes the
    /// rasteriser's rounding), so fixing the slot by sample id makes a sample's image the same
    /// whatever else is in its batch: a resumed run or a shard writes the bytes a whole run would.
    pub fn render_ids(&self, ctx: &GpuContext, positions: &wgpu::Buffer, items: &[(usize, u64)]) -> Result<Vec<Vec<u8>>> {
        let per = self.per_atlas() as u64;
        let mut out = Vec::with_capacity(items.len());
        let mut page: Vec<(usize, u32)> = Vec::new();
        let mut used = std::collections::HashSet::new();
        for &(inst, id) in items {
            let slot = (id % per) as u32;
            if !used.insert(slot) {
                out.extend(self.render_atlas(ctx, positions, &page)?);
                page.clear();
                used.clear();
                used.insert(slot);
            }
            page.push((inst, slot));
        }
        if !page.is_empty() {
            out.extend(self.render_atlas(ctx, positions, &page)?);
        }
        Ok(out)
    }

    fn render_atlas(&self, ctx: &GpuContext, positions: &wgpu::Buffer, page: &[(usize, u32)]) -> Result<Vec<Vec<u8>>> {
        let tile = self.settings.tile();
        let side = self.per_row * tile;
        let t = self.settings.table_colour;
        let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("render atlas") });
        {
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("cloth atlas"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: &self.atlas_msaa,
                    depth_slice: None,
                    resolve_target: Some(&self.atlas_resolve),
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color { r: t[0] as f64, g: t[1] as f64, b: t[2] as f64, a: 1.0 }),
                        store: wgpu::StoreOp::Discard,
                    },
                })],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.depth,
                    depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &self.bind_group, &[]);
            pass.set_vertex_buffer(0, positions.slice(..));
            pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
            for &(inst, slot) in page {
                let (tx, ty) = (slot % self.per_row, slot / self.per_row);
                pass.set_viewport((tx * tile) as f32, (ty * tile) as f32, tile as f32, tile as f32, 0.0, 1.0);
                pass.draw_indexed(0..self.index_count, (inst as u32 * PARTICLES) as i32, 0..1);
            }
        }
        enc.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo { texture: &self.atlas, mip_level: 0, origin: wgpu::Origin3d::ZERO, aspect: wgpu::TextureAspect::All },
            wgpu::TexelCopyBufferInfo { buffer: &self.readback, layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(self.padded_row), rows_per_image: None } },
            wgpu::Extent3d { width: side, height: side, depth_or_array_layers: 1 },
        );
        ctx.queue.submit([enc.finish()]);
        let slice = self.readback.slice(..);
        ctx.map_read_blocking(slice)?;
        let images = {
            let data = slice.get_mapped_range().map_err(|e| Error::ReadBack(e.to_string()))?;
            page.iter().map(|&(_, slot)| self.extract_tile(&data, slot)).collect()
        };
        self.readback.unmap();
        Ok(images)
    }

    /// Cuts one tile out of the mapped atlas and box-filters it to `size²` RGB8.
    fn extract_tile(&self, data: &[u8], slot: u32) -> Vec<u8> {
        let (s, k) = (self.settings.size, self.settings.supersample);
        let tile = s * k;
        let (x0, y0) = ((slot % self.per_row) * tile, (slot / self.per_row) * tile);
        let mut img = vec![0u8; (s * s * 3) as usize];
        let norm = k * k;
        for y in 0..s {
            for x in 0..s {
                let mut acc = [0u32; 3];
                for dy in 0..k {
                    let row = ((y0 + y * k + dy) * self.padded_row) as usize;
                    for dx in 0..k {
                        let at = row + ((x0 + x * k + dx) * 4) as usize;
                        for c in 0..3 {
                            acc[c] += data[at + c] as u32;
                        }
                    }
                }
                let o = ((y * s + x) * 3) as usize;
                for c in 0..3 {
                    img[o + c] = ((acc[c] + norm / 2) / norm) as u8;
                }
            }
        }
        img
    }
}
