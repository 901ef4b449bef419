//! One row of `labels.csv`: the smoothing motion in pixels and metres, the push that made the
//! sample, what re-simulates it, and its health.

use crate::cloth::Material;
use crate::render::Look;
use crate::scene::Scene;
use crate::sim::health::{flags_text, Health, HealthFlag};
use crate::sim::scenario::Push;
use glam::Vec3;

/// Declares [`Column`] from one list of `Variant => "name"` pairs, in file order: the enum, its
/// `ALL` and its names come from the same lines, so they cannot disagree.
macro_rules! columns {
    ($($variant:ident => $name:literal,)*) => {
        /// The columns of `labels.csv`, in file order: the one declaration the writer
        /// ([`LabelRow::to_csv`]) and the readers (`reader`, `merge`, resume) share.
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub enum Column {
            $($variant,)*
        }

        impl Column {
            /// How many columns a row has.
            pub const COUNT: usize = [$($name,)*].len();
            pub const ALL: [Column; Column::COUNT] = [$(Column::$variant,)*];

            pub const fn name(self) -> &'static str {
                match self {
                    $(Column::$variant => $name,)*
                }
            }
        }
    };
}

columns! {
    Id => "id",
    Image => "image",
    Seed => "seed",
    Index => "index",
    GrabU => "grab_u",
    GrabV => "grab_v",
    DropU => "drop_u",
    DropV => "drop_v",
    GrabX => "grab_x",
    GrabY => "grab_y",
    DropX => "drop_x",
    DropY => "drop_y",
    PushAngleDeg => "push_angle_deg",
    PushDistanceM => "push_distance_m",
    PressDxM => "press_dx_m",
    PressDyM => "press_dy_m",
    PushOrigin => "push_origin",
    PushStartU => "push_start_u",
    PushStartV => "push_start_v",
    PushEndU => "push_end_u",
    PushEndV => "push_end_v",
    Pushes => "pushes",
    PushSequence => "push_sequence",
    CameraHeightM => "camera_height_m",
    CameraTiltDeg => "camera_tilt_deg",
    CameraYawDeg => "camera_yaw_deg",
    CameraViewWidthM => "camera_view_width_m",
    CameraTargetXM => "camera_target_x_m",
    CameraTargetYM => "camera_target_y_m",
    Pattern => "pattern",
    ClothRgb => "cloth_rgb",
    TableRgb => "table_rgb",
    ArealDensity => "areal_density_kg_m2",
    BendCompliance => "bend_compliance",
    StretchCompliance => "stretch_compliance",
    TableFriction => "table_friction",
    ClothWidthM => "cloth_width_m",
    ClothHeightM => "cloth_height_m",
    Settled => "settled",
    Substeps => "substeps",
    FinalSpeedMS => "final_speed_m_s",
    CornerErrorM => "corner_error_m",
    MaxStrain => "max_strain",
    MaxStrainOffGrip => "max_strain_off_grip",
    RestStrain => "rest_strain",
    RestCompression => "rest_compression",
    GroundPenetrationM => "ground_penetration_m",
    EffectorPenetrationM => "effector_penetration_m",
    SelfIntersections => "self_intersections",
    Healthy => "healthy",
    HealthFlags => "health_flags",
}

impl Column {
    /// Position in the row.
    pub const fn index(self) -> usize {
        self as usize
    }
}

/// Column names of `labels.csv`, in order.
pub const COLUMNS: [&str; Column::COUNT] = {
    let mut names = [""; Column::COUNT];
    let mut k = 0;
    while k < Column::COUNT {
        names[k] = Column::ALL[k].name();
        k += 1;
    }
    names
};

#[derive(Clone, Debug, PartialEq)]
pub struct LabelRow {
    pub id: u64,
    pub seed: u64,
    /// The last push, as drawn for the flat cloth (the one the labels undo).
    pub push: Push,
    /// Every push in order, as drawn for the flat cloth (the last is `push`).
    pub sequence: Vec<Push>,
    /// The sample's material and look (camera included).
    pub material: Material,
    pub look: Look,
    /// Smoothing motion, undoing the last push: grab where the material the effector pressed
    /// ended up (on the displaced corner), drop where the push started (where that material was:
    /// its place on the flat cloth after one push); pixels (origin top-left, y down, pixel
    /// centres at +0.5) and world metres.
    pub grab_px: [f32; 2],
    pub drop_px: [f32; 2],
    pub grab_m: [f32; 2],
    pub drop_m: [f32; 2],
    pub settled: bool,
    pub substeps: u32,
    /// The fastest particle's speed when the run ended, m/s ([`Health::final_speed`]).
    pub final_speed: f32,
    /// How far the cloth's corner ended from where the push should have left it (the effector's
    /// end point plus the corner's offset from the press point), m.
    pub corner_error: f32,
    /// The health measurements the flags are drawn from (see [`Health`]), so a user can set
    /// their own limits.
    pub max_strain: f32,
    pub max_strain_off_grip: f32,
    pub rest_strain: f32,
    pub rest_compression: f32,
    pub ground_penetration: f32,
    pub effector_penetration: f32,
    pub self_intersections: u32,
    pub flags: Vec<HealthFlag>,
}

/// A corner that ended farther than this from where the push left it is flagged: the push sprang
/// back (the labels still follow the material, so they match the image).
pub const CORNER_ERROR_LIMIT: f32 = 0.01;

/// One simulated sample as [`LabelRow::new`] reads it: its scene, its last push as executed, its
/// health over every push and its final particles.
#[derive(Clone, Copy)]
pub struct Simulated<'a> {
    pub scene: &'a Scene,
    pub placed: &'a Push,
    pub health: &'a Health,
    pub positions: &'a [[f32; 4]],
}

impl LabelRow {
    /// Labels of one simulated sample from its final `positions`, through its scene's camera (the
    /// image's). Grab is the final position of the material point that lay under the press point
    /// (projected at its height: it is what the image shows); drop, the press point on the flat
    /// cloth, is projected at the height of the cloth's particles on the table (`surface_z`).
    /// Where a push springs back, the grab point follows the material, not the effector's end.
    /// `placed` is the last push as executed ([`Push::placed_on`]; the first push itself when
    /// there is one): the drop is where it started.
    pub fn new(id: u64, seed: u64, sample: Simulated<'_>, size: u32, surface_z: f32) -> Self {
        let Simulated { scene, placed, health, positions } = sample;
        let camera = &scene.look.camera;
        let push = scene.pushes().last().expect("a scene has a push");
        let grab = crate::cloth::mesh::material_point(&scene.material, positions, push.press_rest());
        let drop = Vec3::new(placed.start[0], placed.start[1], surface_z);
        let corner = placed.anchor_position(&scene.material, positions);
        let expect = placed.anchor_end();
        let corner_error = ((corner.x - expect[0]).powi(2) + (corner.y - expect[1]).powi(2)).sqrt();
        let mut flags = health.flags.clone();
        if !corner_error.is_finite() || corner_error > CORNER_ERROR_LIMIT {
            flags.push(HealthFlag::Corner { error: corner_error });
        }
        Self {
            id,
            seed,
            push: push.clone(),
            sequence: scene.pushes().cloned().collect(),
            material: scene.material.clone(),
            look: scene.look.clone(),
            grab_px: camera.project(grab, size),
            drop_px: camera.project(drop, size),
            grab_m: [grab.x, grab.y],
            drop_m: [drop.x, drop.y],
            settled: health.settled,
            substeps: health.substeps,
            final_speed: health.final_speed,
            corner_error,
            max_strain: health.max_strain,
            max_strain_off_grip: health.max_strain_off_grip,
            rest_strain: health.rest_strain,
            rest_compression: health.rest_compression,
            ground_penetration: health.max_ground_penetration,
            effector_penetration: health.max_effector_penetration,
            self_intersections: health.self_intersections,
            flags,
        }
    }

    pub fn image_name(id: u64) -> String {
        format!("images/{id:06}.png")
    }

    /// One field of the row, as `labels.csv` writes it. Fixed formatting, so the same sample always
    /// writes the same bytes.
    pub fn field(&self, c: Column) -> String {
        use Column::*;
        match c {
            Id => self.id.to_string(),
            Image => Self::image_name(self.id),
            Seed => self.seed.to_string(),
            Index => self.push.index.to_string(),
            GrabU => format!("{:.3}", self.grab_px[0]),
            GrabV => format!("{:.3}", self.grab_px[1]),
            DropU => format!("{:.3}", self.drop_px[0]),
            DropV => format!("{:.3}", self.drop_px[1]),
            GrabX => format!("{:.6}", self.grab_m[0]),
            GrabY => format!("{:.6}", self.grab_m[1]),
            DropX => format!("{:.6}", self.drop_m[0]),
            DropY => format!("{:.6}", self.drop_m[1]),
            PushAngleDeg => format!("{:.4}", self.push.angle_deg),
            PushDistanceM => format!("{:.6}", self.push.distance),
            PressDxM => format!("{:.6}", self.push.press_offset[0]),
            PressDyM => format!("{:.6}", self.push.press_offset[1]),
            PushOrigin => self.push.origin.name().to_string(),
            PushStartU => format!("{:.5}", self.material.cloth_uv([self.push.start[0], self.push.start[1]])[0]),
            PushStartV => format!("{:.5}", self.material.cloth_uv([self.push.start[0], self.push.start[1]])[1]),
            PushEndU => format!("{:.5}", self.material.cloth_uv([self.push.end[0], self.push.end[1]])[0]),
            PushEndV => format!("{:.5}", self.material.cloth_uv([self.push.end[0], self.push.end[1]])[1]),
            Pushes => self.sequence.len().to_string(),
            PushSequence => {
                self.sequence.iter().map(|p| sequence_entry(&self.material, p)).collect::<Vec<_>>().join(";")
            }
            CameraHeightM => format!("{:.5}", self.look.camera.height),
            CameraTiltDeg => format!("{:.4}", self.look.camera.tilt_deg),
            CameraYawDeg => format!("{:.4}", self.look.camera.yaw_deg),
            CameraViewWidthM => format!("{:.6}", self.look.camera.view_width),
            CameraTargetXM => format!("{:.6}", self.look.camera.target[0]),
            CameraTargetYM => format!("{:.6}", self.look.camera.target[1]),
            Pattern => self.look.pattern.name().to_string(),
            ClothRgb => hex(self.look.cloth_colour),
            TableRgb => hex(self.look.table_colour),
            ArealDensity => format!("{:.5}", self.material.areal_density),
            BendCompliance => format!("{:.5}", self.material.bend_compliance),
            StretchCompliance => format!("{:.4e}", self.material.stretch_compliance),
            TableFriction => format!("{:.4}", self.material.table_static_friction),
            ClothWidthM => format!("{:.5}", self.material.size[0]),
            ClothHeightM => format!("{:.5}", self.material.size[1]),
            Settled => (self.settled as u8).to_string(),
            Substeps => self.substeps.to_string(),
            FinalSpeedMS => format!("{:.6}", self.final_speed),
            CornerErrorM => format!("{:.6}", self.corner_error),
            MaxStrain => format!("{:.4}", self.max_strain),
            MaxStrainOffGrip => format!("{:.4}", self.max_strain_off_grip),
            RestStrain => format!("{:.4}", self.rest_strain),
            RestCompression => format!("{:.4}", self.rest_compression),
            GroundPenetrationM => format!("{:.6}", self.ground_penetration),
            EffectorPenetrationM => format!("{:.6}", self.effector_penetration),
            SelfIntersections => self.self_intersections.to_string(),
            Healthy => (self.flags.is_empty() as u8).to_string(),
            // Quoted (written so since the first datasets; the bytes are pinned by DATA_REVISION),
            // and last: a line cut short by a kill lacks its closing quote.
            HealthFlags => format!("\"{}\"", flags_text(&self.flags).replace('"', "'")),
        }
    }

    /// The CSV line (no newline).
    pub fn to_csv(&self) -> String {
        Column::ALL.iter().map(|&c| self.field(c)).collect::<Vec<_>>().join(",")
    }

    pub fn header() -> String {
        COLUMNS.join(",")
    }
}

/// One push of `push_sequence`: `origin:u:v:angle_deg:distance_m`, (u, v) the pressed
/// material's flat-cloth coordinates (no commas, so the row still splits on them).
fn sequence_entry(material: &Material, p: &Push) -> String {
    let [u, v] = material.cloth_uv(p.press_rest());
    format!("{}:{u:.5}:{v:.5}:{:.4}:{:.6}", p.origin.name(), p.angle_deg, p.distance)
}

/// A colour as `#rrggbb` (0..1 per channel, rounded).
fn hex(c: [f32; 3]) -> String {
    let b = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    format!("#{:02x}{:02x}{:02x}", b(c[0]), b(c[1]), b(c[2]))
}

/// The fields of one `labels.csv` line.
fn line_fields(line: &str) -> Option<csv::StringRecord> {
    // One line: a buffer of its length, not the reader's default 8 KB (merge reads every row).
    let mut reader = csv::ReaderBuilder::new()
        .has_headers(false)
        .flexible(true)
        .buffer_capacity(line.len().max(1))
        .from_reader(line.as_bytes());
    reader.records().next()?.ok()
}

/// Whether a `labels.csv` data line says the sample settled, is healthy, and has layers
/// crossing.
pub fn line_tally(line: &str) -> (bool, bool, bool) {
    let fields = line_fields(line).unwrap_or_default();
    let flag = |c: Column| fields.get(c.index()) == Some("1");
    let crossing = fields.get(Column::SelfIntersections.index()).is_some_and(|f| f != "0");
    (flag(Column::Settled), flag(Column::Healthy), crossing)
}

/// The id of a `labels.csv` line (its first field), if it is a complete data line: every column,
/// and the closing quote of the last (a line cut short by a kill loses it).
pub fn line_id(line: &str) -> Option<u64> {
    let fields = line_fields(line)?;
    if fields.len() != COLUMNS.len() || !line.ends_with('"') {
        return None;
    }
    fields.get(0)?.parse().ok()
}
