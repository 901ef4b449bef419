//! The cloth render pipeline: an MSAA atlas of tiles, one cloth per tile, each with its own look,
//! drawn straight from the simulator's position buffer; one read-back per atlas; supersampled
//! tiles are box-filtered down on the CPU. With `aux`, a second atlas at the saved size holds
//! each pixel's depth and flat-cloth coordinates (the depth, mask and uv outputs).

use super::atlas::{Atlas, DEPTH_FORMAT};
use super::look::{add_sensor_noise, Look, LookGpu};
use super::{Camera, RenderSettings, Shading};
use crate::cloth::footprint::Footprint;
use crate::cloth::{self, PARTICLES};
use crate::infra::gpu_context::GpuContext;
use crate::{Error, Result};
use wgpu::util::DeviceExt;

const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const AUX_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba32Float;
const MSAA: u32 = 4;
/// Side of one cloth's tile of the shadow atlas, px (0.86 mm a texel over the light's 22 cm).
const SHADOW_TILE: u32 = 256;
/// Largest side of the shadow atlas, px (lavapipe's texture limit).
const SHADOW_ATLAS_MAX: u32 = 16384;
/// Depth offset of the shadow test, in the shadow map's 0..1 depth (2 mm of its 0.4 m): more than a
/// filtered texel's slope on a table lit from 40°, less than a fold's layers (3 mm) apart.
const SHADOW_BIAS: f32 = 0.005;

/// One cloth to draw: its instance in the position buffer, its sample id (which fixes its atlas
/// slot) and its look.
#[derive(Clone, Copy, Debug)]
pub struct Item<'a> {
    pub instance: usize,
    pub id: u64,
    pub look: &'a Look,
    /// The flat cloth's width and height, m (`Material::size`).
    pub size: [f32; 2],
    /// Its positions on the CPU (m), when the table under it takes its shadow.
    pub cloth: Option<&'a [[f32; 4]]>,
}

/// One drawn cloth: RGB8 `size²·3` bytes, and with `aux` per pixel (depth along the optical axis
/// in m, flat-cloth u, v in 0..1, 1 on the cloth and 0 on the table).
#[derive(Clone, Debug)]
pub struct Drawn {
    pub rgb: Vec<u8>,
    pub aux: Option<Vec<[f32; 4]>>,
}

/// A pipeline drawing `vs` with `fs` into `target` (`None`: depth only, for the shadow map), with
/// the shader's `override` constants set.
fn build_pipeline(
    dev: &wgpu::Device,
    module: &wgpu::ShaderModule,
    layout: &wgpu::PipelineLayout,
    (label, vs, fs): (&str, &str, &str),
    samples: u32,
    target: Option<wgpu::TextureFormat>,
    constants: &[(&str, f64)],
) -> wgpu::RenderPipeline {
    let targets =
        [target.map(|format| wgpu::ColorTargetState { format, blend: None, write_mask: wgpu::ColorWrites::ALL })];
    let options = || wgpu::PipelineCompilationOptions { constants, ..Default::default() };
    dev.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(label),
        layout: Some(layout),
        vertex: wgpu::VertexState { module, entry_point: Some(vs), compilation_options: options(), buffers: &[] },
        primitive: wgpu::PrimitiveState { cull_mode: None, ..Default::default() },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(true),
            depth_compare: Some(wgpu::CompareFunction::Less),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample: wgpu::MultisampleState { count: samples, ..Default::default() },
        fragment: target.map(|_| wgpu::FragmentState {
            module,
            entry_point: Some(fs),
            compilation_options: options(),
            targets: &targets,
        }),
        multiview_mask: None,
        cache: None,
    })
}

/// The colour pass's pipelines, one per pattern, each built on first use: a pattern is an
/// `override` constant, so each pipeline holds only its own pattern's code (llvmpipe runs every
/// branch of a shader for every pixel, taken or not).
struct ClothPipelines {
    module: wgpu::ShaderModule,
    layout: wgpu::PipelineLayout,
    entry: (&'static str, &'static str),
    shadows: bool,
    by_pattern: [std::sync::OnceLock<wgpu::RenderPipeline>; 6],
}

impl ClothPipelines {
    fn get(&self, dev: &wgpu::Device, pattern: super::Pattern) -> &wgpu::RenderPipeline {
        self.by_pattern[pattern as usize].get_or_init(|| {
            let constants = [("SHADOWS", self.shadows as u32 as f64), ("PATTERN", pattern as u32 as f64)];
            build_pipeline(
                dev,
                &self.module,
                &self.layout,
                ("cloth render", self.entry.0, self.entry.1),
                MSAA,
                Some(COLOR_FORMAT),
                &constants,
            )
        })
    }
}

/// The shadow pass: its pipeline, the atlas's side in tiles, and the particle grid's triangles
/// (shadows are cast by the particle grid itself: the refined surface lies within the bias of it,
/// and costs several times as much to draw).
struct Shadow {
    pipeline: wgpu::RenderPipeline,
    per_row: u32,
    indices: wgpu::Buffer,
    index_count: u32,
}

/// The aux pass: its pipelines and atlas.
struct Aux {
    cloth: wgpu::RenderPipeline,
    atlas: Atlas,
}

/// Renders cloths into RGB8 images (and, with `aux`, depth and flat-cloth coordinates).
pub struct ClothRenderer {
    cloth: ClothPipelines,
    /// Bindings of the colour and aux passes (looks, positions, shadow map), and of the shadow
    /// pass (looks, positions).
    layout: wgpu::BindGroupLayout,
    shadow_layout: wgpu::BindGroupLayout,
    looks: wgpu::Buffer,
    /// Bytes from one cloth's look record to the next (the device's uniform offset alignment).
    look_stride: u64,
    /// The triangles drawn: the particle grid's (flat), or the refined grid's (smooth).
    indices: wgpu::Buffer,
    index_count: u32,
    shadow: Option<Shadow>,
    /// The shadow atlas (1×1 and unused without shadows) and its comparison sampler.
    shadow_view: wgpu::TextureView,
    shadow_sampler: wgpu::Sampler,
    settings: RenderSettings,
    /// The settings' own look, for callers that give none.
    default_look: Look,
    /// Tiles per atlas row; an atlas holds `per_row²` cloths.
    pub per_row: u32,
    atlas: Atlas,
    aux: Option<Aux>,
}

impl ClothRenderer {
    /// A renderer of `settings`' images; `aux` adds the depth/uv/mask pass.
    pub fn new(ctx: &GpuContext, settings: &RenderSettings, aux: bool) -> Result<Self> {
        settings.validate()?;
        let dev = &ctx.device;
        let tile = settings.tile();
        let max_side = ctx.limits.max_texture_dimension_2d.min(4096).max(tile);
        if tile > ctx.limits.max_texture_dimension_2d {
            return Err(Error::Gpu(format!(
                "a {tile}² tile exceeds this adapter's {} px texture limit; lower --size or the supersampling",
                ctx.limits.max_texture_dimension_2d
            )));
        }
        // An atlas of per_row² tiles, capped so its MSAA colour and depth stay within ~256 MiB each.
        let mut per_row = (max_side / tile).max(1);
        while per_row > 1 && (per_row * tile) as u64 * (per_row * tile) as u64 * 4 * MSAA as u64 > 256 << 20 {
            per_row -= 1;
        }
        // Small images fit many cloths an atlas, each with a full shadow tile: fewer, so that the
        // shadow atlas stays within the texture limit (and 16384 px whatever the device allows,
        // so every device lays the cloths out alike). Where it fitted before, nothing changes.
        if settings.shading == Shading::Smooth && settings.shadows {
            per_row = per_row.min((ctx.limits.max_texture_dimension_2d.min(SHADOW_ATLAS_MAX) / SHADOW_TILE).max(1));
        }
        let atlas = Atlas::new(dev, "atlas", per_row * tile, MSAA, COLOR_FORMAT, 4);
        let per_atlas = (per_row * per_row) as u64;
        // One look record per cloth, each at an offset the device can bind dynamically.
        let look_size = std::mem::size_of::<LookGpu>() as u64;
        let look_stride = look_size.next_multiple_of(ctx.limits.min_uniform_buffer_offset_alignment as u64);
        let looks = dev.create_buffer(&wgpu::BufferDescriptor {
            label: Some("render looks"),
            size: per_atlas * look_stride,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let entry = |binding: u32, visibility: wgpu::ShaderStages, ty: wgpu::BindingType| wgpu::BindGroupLayoutEntry {
            binding,
            visibility,
            ty,
            count: None,
        };
        let storage = wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only: true },
            has_dynamic_offset: false,
            min_binding_size: None,
        };
        let look = wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: true,
            min_binding_size: std::num::NonZeroU64::new(look_size),
        };
        let geometry =
            [entry(0, wgpu::ShaderStages::VERTEX_FRAGMENT, look), entry(1, wgpu::ShaderStages::VERTEX, storage)];
        let shadow_layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow layout"),
            entries: &geometry,
        });
        let layout = dev.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("render layout"),
            entries: &[
                geometry[0],
                geometry[1],
                entry(
                    2,
                    wgpu::ShaderStages::FRAGMENT,
                    wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Depth,
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                ),
                entry(
                    3,
                    wgpu::ShaderStages::FRAGMENT,
                    wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Comparison),
                ),
            ],
        });
        let smooth = settings.shading == Shading::Smooth;
        let sub = if smooth { settings.subdivision } else { 1 };
        let constants = format!("const SUBDIVISION = {sub}u;\nconst SHADOW_BIAS = {SHADOW_BIAS:e};\n");
        let source = format!("{}{constants}{}{}", cloth::wgsl_constants(), LookGpu::wgsl(), include_str!("cloth.wgsl"));
        let module = dev.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("cloth.wgsl"),
            source: wgpu::ShaderSource::Wgsl(source.into()),
        });
        let colour_pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("render"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let shadow_pl = dev.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("shadow"),
            bind_group_layouts: &[Some(&shadow_layout)],
            immediate_size: 0,
        });
        let shadows = smooth && settings.shadows;
        let pipeline = |label: &str, vs: &str, fs: &str, samples: u32, target: Option<wgpu::TextureFormat>| {
            let layout = if target.is_some() { &colour_pl } else { &shadow_pl };
            build_pipeline(
                dev,
                &module,
                layout,
                (label, vs, fs),
                samples,
                target,
                &[("SHADOWS", shadows as u32 as f64)],
            )
        };
        let (vs, fs) = if smooth { ("vs_surface", "fs_smooth") } else { ("vs_cloth", "fs_flat") };
        let cloth_pipeline = ClothPipelines {
            module: module.clone(),
            layout: colour_pl.clone(),
            entry: (vs, fs),
            shadows,
            by_pattern: Default::default(),
        };
        let aux = aux.then(|| Aux {
            cloth: pipeline("cloth aux render", vs, "fs_aux_cloth", 1, Some(AUX_FORMAT)),
            atlas: Atlas::new(dev, "aux atlas", per_row * settings.size, 1, AUX_FORMAT, 16),
        });
        let shadow = shadows.then(|| {
            let tris: Vec<u32> = cloth::triangles().into_iter().flatten().collect();
            let indices = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("shadow triangles"),
                contents: bytemuck::cast_slice(&tris),
                usage: wgpu::BufferUsages::INDEX,
            });
            Shadow {
                pipeline: pipeline("shadow render", "vs_shadow", "", 1, None),
                per_row,
                indices,
                index_count: tris.len() as u32,
            }
        });
        let shadow_side = shadow.as_ref().map_or(1, |s| s.per_row * SHADOW_TILE);
        let shadow_view = dev
            .create_texture(&wgpu::TextureDescriptor {
                label: Some("shadow atlas"),
                size: wgpu::Extent3d { width: shadow_side, height: shadow_side, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: DEPTH_FORMAT,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            })
            .create_view(&Default::default());
        let shadow_sampler = dev.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("shadow sampler"),
            mag_filter: wgpu::FilterMode::Nearest,
            min_filter: wgpu::FilterMode::Nearest,
            compare: Some(wgpu::CompareFunction::LessEqual),
            ..Default::default()
        });
        let tris: Vec<u32> =
            if smooth { cloth::refined_triangles(sub) } else { cloth::triangles() }.into_iter().flatten().collect();
        let indices = dev.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("cloth triangles"),
            contents: bytemuck::cast_slice(&tris),
            usage: wgpu::BufferUsages::INDEX,
        });
        Ok(Self {
            cloth: cloth_pipeline,
            layout,
            shadow_layout,
            looks,
            look_stride,
            indices,
            index_count: tris.len() as u32,
            shadow,
            shadow_view,
            shadow_sampler,
            default_look: Look::from_settings(settings),
            settings: settings.clone(),
            per_row,
            atlas,
            aux,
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
    /// per instance, each the paper's 10 cm square) with the settings' look and returns one RGB8 image (`size²·3` bytes) per
    /// instance, in order. Instance `k` goes to atlas slot `k mod per_atlas`.
    pub fn render(
        &self,
        ctx: &GpuContext,
        positions: &wgpu::Buffer,
        range: std::ops::Range<usize>,
    ) -> Result<Vec<Vec<u8>>> {
        let items: Vec<Item> = range
            .map(|k| Item {
                instance: k,
                id: k as u64,
                look: &self.default_look,
                size: [crate::cloth::SIZE; 2],
                cloth: None,
            })
            .collect();
        Ok(self.render_items(ctx, positions, &items)?.into_iter().map(|d| d.rgb).collect())
    }

    /// The settings' look.
    pub fn default_look(&self) -> &Look {
        &self.default_look
    }

    /// Renders `items`: each item's instance of `positions` is drawn with its look in the atlas
    /// slot `id mod per_atlas`. A cloth's pixels depend on its slot (the viewport offset changes
    /// the rasteriser's rounding), so fixing the slot by sample id makes a sample's image the same
    /// whatever else is in its batch: a resumed run or a shard writes the bytes a whole run would.
    pub fn render_items(&self, ctx: &GpuContext, positions: &wgpu::Buffer, items: &[Item]) -> Result<Vec<Drawn>> {
        let per = self.per_atlas() as u64;
        let mut out = Vec::with_capacity(items.len());
        let mut page: Vec<(Item, u32)> = Vec::new();
        let mut used = std::collections::HashSet::new();
        for &item in items {
            let slot = (item.id % per) as u32;
            if !used.insert(slot) {
                out.extend(self.render_atlas(ctx, positions, &page)?);
                page.clear();
                used.clear();
                used.insert(slot);
            }
            page.push((item, slot));
        }
        if !page.is_empty() {
            out.extend(self.render_atlas(ctx, positions, &page)?);
        }
        Ok(out)
    }

    fn render_atlas(&self, ctx: &GpuContext, positions: &wgpu::Buffer, page: &[(Item, u32)]) -> Result<Vec<Drawn>> {
        let shadow_per_row = self.shadow.as_ref().map_or(0, |s| s.per_row);
        let mut records = vec![0u8; page.len() * self.look_stride as usize];
        for ((it, slot), at) in page.iter().zip(records.chunks_mut(self.look_stride as usize)) {
            let r =
                it.look.gpu(it.instance as u32 * PARTICLES, it.size, self.settings.height_tint, *slot, shadow_per_row);
            at[..std::mem::size_of::<LookGpu>()].copy_from_slice(bytemuck::bytes_of(&r));
        }
        ctx.queue.write_buffer(&self.looks, 0, &records);
        let look = wgpu::BufferBinding {
            buffer: &self.looks,
            offset: 0,
            size: std::num::NonZeroU64::new(std::mem::size_of::<LookGpu>() as u64),
        };
        let geometry = [
            wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::Buffer(look) },
            wgpu::BindGroupEntry { binding: 1, resource: positions.as_entire_binding() },
        ];
        let bind_group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("render bind group"),
            layout: &self.layout,
            entries: &[
                geometry[0].clone(),
                geometry[1].clone(),
                wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::TextureView(&self.shadow_view) },
                wgpu::BindGroupEntry { binding: 3, resource: wgpu::BindingResource::Sampler(&self.shadow_sampler) },
            ],
        });
        // The paper's plain table is the clear colour. Any other table is laid under the cloth on
        // the CPU, at the saved size: the cloth is drawn over a transparent clear, so each resolved
        // pixel's alpha is the cloth's coverage (a shaded table cost lavapipe more than the cloth).
        let t = self.settings.table_colour;
        let composite = page.iter().any(|(it, _)| !it.look.plain_table() || it.look.table_colour != t);
        let clear = if composite {
            wgpu::Color::TRANSPARENT
        } else {
            wgpu::Color { r: t[0] as f64, g: t[1] as f64, b: t[2] as f64, a: 1.0 }
        };
        let mut enc =
            ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("render atlas") });
        if let Some(shadow) = &self.shadow {
            let group = ctx.device.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("shadow bind group"),
                layout: &self.shadow_layout,
                entries: &geometry,
            });
            self.shadow_pass(&mut enc, &group, shadow, page);
        }
        let target = PassTarget { atlas: &self.atlas, clear, tile: self.settings.tile() };
        self.pass(&mut enc, &bind_group, target, &|it| self.cloth.get(&ctx.device, it.look.pattern), page);
        self.atlas.copy_out(&mut enc);
        if let Some(aux) = &self.aux {
            let target = PassTarget { atlas: &aux.atlas, clear: wgpu::Color::TRANSPARENT, tile: self.settings.size };
            self.pass(&mut enc, &bind_group, target, &|_| &aux.cloth, page);
            aux.atlas.copy_out(&mut enc);
        }
        ctx.queue.submit([enc.finish()]);
        // The cloth's shadow on a composited table, while the GPU draws.
        let shadows = self.table_shadows(page, composite);
        let mut rgb: Vec<Vec<u8>> = self.read(ctx, &self.atlas, |data| {
            page.iter()
                .zip(&shadows)
                .map(|((it, slot), sh)| self.extract_tile(data, *slot, composite.then_some((it.look, sh.as_ref()))))
                .collect()
        })?;
        for ((it, _), img) in page.iter().zip(&mut rgb) {
            add_sensor_noise(img, it.look.sensor_noise, it.look.noise_seed);
        }
        let aux = match &self.aux {
            Some(aux) => self.read(ctx, &aux.atlas, |data| {
                page.iter().map(|(it, slot)| Some(self.extract_aux(&aux.atlas, data, *slot, &it.look.camera))).collect()
            })?,
            None => vec![None; page.len()],
        };
        Ok(rgb.into_iter().zip(aux).map(|(rgb, aux)| Drawn { rgb, aux }).collect())
    }

    /// Records one pass over the page into the target's atlas: each cloth in its tile, with the
    /// pipeline `cloth` gives for it.
    fn pass<'p>(
        &self,
        enc: &mut wgpu::CommandEncoder,
        bind_group: &wgpu::BindGroup,
        target: PassTarget<'_>,
        cloth: &dyn Fn(&Item) -> &'p wgpu::RenderPipeline,
        page: &[(Item, u32)],
    ) {
        let PassTarget { atlas, clear, tile } = target;
        let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("cloth atlas"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view: &atlas.target,
                depth_slice: None,
                resolve_target: atlas.resolve.as_ref(),
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(clear),
                    store: if atlas.resolve.is_some() { wgpu::StoreOp::Discard } else { wgpu::StoreOp::Store },
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &atlas.depth,
                depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Discard }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_index_buffer(self.indices.slice(..), wgpu::IndexFormat::Uint32);
        for (k, (item, slot)) in page.iter().enumerate() {
            let (tx, ty) = (slot % self.per_row, slot / self.per_row);
            pass.set_viewport((tx * tile) as f32, (ty * tile) as f32, tile as f32, tile as f32, 0.0, 1.0);
            pass.set_pipeline(cloth(item));
            pass.set_bind_group(0, bind_group, &[(k as u64 * self.look_stride) as u32]);
            pass.draw_indexed(0..self.index_count, 0, 0..1);
        }
    }

    /// Draws each cloth of the page from its key light into its tile of the shadow atlas.
    fn shadow_pass(
        &self,
        enc: &mut wgpu::CommandEncoder,
        bind_group: &wgpu::BindGroup,
        shadow: &Shadow,
        page: &[(Item, u32)],
    ) {
        let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("shadow atlas"),
            color_attachments: &[],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &self.shadow_view,
                depth_ops: Some(wgpu::Operations { load: wgpu::LoadOp::Clear(1.0), store: wgpu::StoreOp::Store }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        pass.set_pipeline(&shadow.pipeline);
        pass.set_index_buffer(shadow.indices.slice(..), wgpu::IndexFormat::Uint32);
        for (k, &(_, slot)) in page.iter().enumerate() {
            let (tx, ty) = (slot % shadow.per_row, slot / shadow.per_row);
            pass.set_viewport(
                (tx * SHADOW_TILE) as f32,
                (ty * SHADOW_TILE) as f32,
                SHADOW_TILE as f32,
                SHADOW_TILE as f32,
                0.0,
                1.0,
            );
            pass.set_bind_group(0, bind_group, &[(k as u64 * self.look_stride) as u32]);
            pass.draw_indexed(0..shadow.index_count, 0, 0..1);
        }
    }

    /// Maps `atlas`'s read-back, hands its bytes to `f`, unmaps.
    fn read<T>(&self, ctx: &GpuContext, atlas: &Atlas, f: impl FnOnce(&[u8]) -> T) -> Result<T> {
        let slice = atlas.readback.slice(..);
        ctx.map_read_blocking(slice)?;
        let out = {
            let data = slice.get_mapped_range().map_err(|e| Error::ReadBack(e.to_string()))?;
            f(&data)
        };
        atlas.readback.unmap();
        Ok(out)
    }

    /// Cuts one tile out of the mapped aux atlas; where no cloth was drawn, the depth is the
    /// table's along `camera`'s axis.
    fn extract_aux(&self, atlas: &Atlas, data: &[u8], slot: u32, camera: &Camera) -> Vec<[f32; 4]> {
        let s = self.settings.size;
        let (x0, y0) = ((slot % self.per_row) * s, (slot / self.per_row) * s);
        let table = camera.table_points(s);
        let mut out = Vec::with_capacity((s * s) as usize);
        for y in 0..s {
            let row = ((y0 + y) * atlas.padded_row) as usize + (x0 * 16) as usize;
            for (x, p) in bytemuck::cast_slice::<u8, [f32; 4]>(&data[row..row + (s * 16) as usize]).iter().enumerate() {
                out.push(if p[3] > 0.0 { *p } else { [table(x as u32, y).1, 0.0, 0.0, 0.0] });
            }
        }
        out
    }

    /// Each item's shadow on the table (the cloth laid onto it along the key light), where the
    /// table is composited, the key light casts shadows and the item brings its positions; on
    /// every core.
    fn table_shadows(&self, page: &[(Item, u32)], composite: bool) -> Vec<Option<Footprint>> {
        use rayon::prelude::*;
        let cast = composite && self.cloth.shadows;
        page.par_iter()
            .map(|(it, _)| {
                it.cloth
                    .filter(|_| cast)
                    .map(|c| Footprint::shadow(c, glam::Vec3::from(it.look.light_direction).normalize()))
            })
            .collect()
    }

    /// Cuts one tile out of the mapped atlas and box-filters it to `size²` RGB8; with a `look`, the
    /// tile's alpha is the cloth's coverage and its table goes under it (premultiplied cloth plus
    /// (1 − coverage) × table), darkened where the cloth's `shadow` falls.
    fn extract_tile(&self, data: &[u8], slot: u32, look: Option<(&Look, Option<&Footprint>)>) -> Vec<u8> {
        let (s, k) = (self.settings.size, self.settings.supersample);
        let tile = s * k;
        let (x0, y0) = ((slot % self.per_row) * tile, (slot / self.per_row) * tile);
        let padded_row = self.atlas.padded_row;
        let table = look.map(|(l, shadow)| (l, shadow, l.camera.table_points(s)));
        let norm = k * k;
        let mut img = vec![0u8; (s * s * 3) as usize];
        for y in 0..s {
            for x in 0..s {
                // The k × k block's RGBA sums.
                let mut acc = [0u32; 4];
                for dy in 0..k {
                    let row = ((y0 + y * k + dy) * padded_row) as usize;
                    for dx in 0..k {
                        let at = row + ((x0 + x * k + dx) * 4) as usize;
                        for c in 0..4 {
                            acc[c] += data[at + c] as u32;
                        }
                    }
                }
                let o = ((y * s + x) * 3) as usize;
                match &table {
                    None => {
                        for c in 0..3 {
                            img[o + c] = ((acc[c] + norm / 2) / norm) as u8;
                        }
                    }
                    Some((look, shadow, points)) => {
                        let uncovered = 1.0 - acc[3] as f32 / (255 * norm) as f32;
                        let under = if uncovered > 0.0 {
                            let at = points(x, y).0;
                            look.table_at(at, 1.0 - shadow.map_or(0.0, |sh| sh.share_at(at)))
                        } else {
                            [0.0; 3]
                        };
                        for c in 0..3 {
                            img[o + c] = (acc[c] as f32 / norm as f32 + uncovered * 255.0 * under[c])
                                .round()
                                .clamp(0.0, 255.0) as u8;
                        }
                    }
                }
            }
        }
        img
    }
}

/// Where one atlas pass draws: the atlas, its clear colour and the side of its tiles (px).
#[derive(Clone, Copy)]
struct PassTarget<'a> {
    atlas: &'a Atlas,
    clear: wgpu::Color,
    tile: u32,
}
