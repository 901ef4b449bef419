//! Structs shared bit for bit by Rust and WGSL. Each is declared once, in [`gpu_struct!`], which
//! emits both the `#[repr(C)]` Rust struct and its WGSL twin, so their layouts cannot drift apart.

/// Scalar types allowed in GPU structs (4-byte scalars only, so std430 and `repr(C)` agree).
pub trait WgslScalar {
    const WGSL: &'static str;
}
impl WgslScalar for f32 {
    const WGSL: &'static str = "f32";
}
impl WgslScalar for u32 {
    const WGSL: &'static str = "u32";
}

impl WgslScalar for [f32; 4] {
    const WGSL: &'static str = "vec4<f32>";
}
impl WgslScalar for [u32; 4] {
    const WGSL: &'static str = "vec4<u32>";
}
impl WgslScalar for [[f32; 4]; 4] {
    const WGSL: &'static str = "mat4x4<f32>";
}

/// Vector and matrix fields must each be 16-byte aligned in both layouts: put them in structs
/// made only of whole vec4s (the renderer's `LookGpu`), never beside scalars.
macro_rules! gpu_struct {
    ($(#[$m:meta])* pub struct $name:ident { $( $(#[$fm:meta])* pub $field:ident : $ty:ty ),* $(,)? }) => {
        $(#[$m])*
        #[repr(C)]
        #[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable, serde::Serialize)]
        pub struct $name { $( $(#[$fm])* pub $field: $ty ),* }

        impl $name {
            /// The WGSL declaration of this struct.
            pub fn wgsl() -> String {
                let mut s = format!("struct {} {{\n", stringify!($name));
                $( s.push_str(&format!("    {}: {},\n", stringify!($field), <$ty as WgslScalar>::WGSL)); )*
                s.push_str("}\n");
                s
            }
        }
    };
}

pub(crate) use gpu_struct;

gpu_struct! {
    /// Everything one instance needs: its effector trajectory and its material. Lengths in m, times
    /// in s, compliances in m/N.
    pub struct InstanceParams {
        /// Press point (where the push starts), world xy.
        pub start_x: f32,
        pub start_y: f32,
        /// Where the push ends, world xy.
        pub end_x: f32,
        pub end_y: f32,
        /// Effector centre height while pushing, and while hovering clear of the cloth.
        pub press_z: f32,
        pub hover_z: f32,
        /// Phase durations: descend and press, push, hold still at the end, lift.
        pub t_descend: f32,
        pub t_push: f32,
        pub t_dwell: f32,
        pub t_lift: f32,
        /// Longest settle after the lift; settled when no particle moved faster than settle_speed (m/s) on
        /// average since the previous check.
        pub t_settle_max: f32,
        pub settle_speed: f32,
        pub inv_mass: f32,
        pub gravity: f32,
        pub damping: f32,
        pub thickness: f32,
        pub roughness: f32,
        pub stretch_compliance: f32,
        pub shear_compliance: f32,
        pub bend_compliance: f32,
        pub self_distance: f32,
        pub table_mu_s: f32,
        pub table_mu_k: f32,
        pub effector_mu_s: f32,
        pub effector_mu_k: f32,
        /// Relaxation of the layer-separation gather.
        pub relaxation: f32,
        /// How far the effector may sink into the cloth's thickness without pushing it aside, m:
        /// the squeezed cloth under a pressing effector.
        pub press_depth: f32,
        /// Compliance of stretch and shear edges while shorter than at rest (or than at the start
        /// of the motion, if shorter), m/N; while the effector is in play, and after it lifted.
        pub compression_compliance: f32,
        /// The same once the effector has lifted clear, m/N.
        pub settle_compression_compliance: f32,
        /// Stiffness-proportional damping of the distance constraints, s.
        pub constraint_damping: f32,
        /// Friction coefficient between touching layers of the cloth.
        pub self_friction: f32,
        /// Rest (flat-cloth) xy of the material point the effector grips, m: the tether measures
        /// reach in the cloth's own coordinates, so a push may start on a deformed cloth.
        pub grip_x: f32,
        pub grip_y: f32,
        /// Substep length once the effector has lifted (the motion's is `StepUniform::dt`), s.
        pub settle_dt: f32,
        /// Relaxation of the layer-separation push once the effector has lifted (layer friction
        /// keeps `relaxation`).
        pub settle_relaxation: f32,
        /// The flat cloth's bottom-left corner (particle 0), world xy, m.
        pub corner_x: f32,
        pub corner_y: f32,
        /// Rest lengths of the cloth's grid: a cell's edge along x and along y, and its diagonal,
        /// m (`Material::cell`, `Material::cell_diagonal`).
        pub cell_x: f32,
        pub cell_y: f32,
        pub cell_diagonal: f32,
        /// `model::layer_reach`, `model::effector_reach` and `model::grip_zone` of this cloth's
        /// cells, m.
        pub layer_reach: f32,
        pub effector_reach: f32,
        pub grip_zone: f32,
        /// Side of its self-collision hash cells (`model::hash_cell`), m, and that squared (in
        /// f32): layer candidates lie closer than one cell sideways.
        pub hash_cell: f32,
        pub layer_list_reach_sq: f32,
        /// How high the grip raises the gripped material mid-drag (a lifting grasp), m: it rises
        /// over the first [`model::LIFT_RAMP`] of the drag and is laid down over the last; 0 for
        /// a press (the paper's), whose material slides along at the press height.
        ///
        /// [`model::LIFT_RAMP`]: super::model::LIFT_RAMP
        pub grip_lift: f32,
        pub _pad2: f32,
        pub _pad3: f32,
    }
}

impl InstanceParams {
    /// The flat cloth's width and height, m (the corner lies at minus half of each, exactly).
    pub fn cloth_size(&self) -> [f32; 2] {
        [-2.0 * self.corner_x, -2.0 * self.corner_y]
    }
}

gpu_struct! {
    /// Per-instance progress and health, written by the check kernel (and its CPU twin).
    pub struct InstanceState {
        /// 1 once the instance stopped stepping (settled, hit the settle cap, or went non-finite).
        pub done: u32,
        /// 1 when it stopped because it came to rest.
        pub settled: u32,
        /// Substep count at which it stopped.
        pub done_step: u32,
        /// 1 if any position or velocity was NaN or infinite at a check.
        pub non_finite: u32,
        /// Fastest particle at the latest check, m/s: its displacement since the check before,
        /// divided by the time between them (a still cloth that jitters in place reads as still).
        pub max_speed: f32,
        /// Largest stretch (length/rest − 1) of a structural edge seen at any check.
        pub max_strain: f32,
        /// Deepest particle below its rest height above the table seen at any check, m.
        pub max_ground_penetration: f32,
        /// Deepest particle inside the effector (beyond contact distance) seen at any check, m.
        pub max_effector_penetration: f32,
        /// 1 if a self-collision hash cell ever held more particles than it has slots, or a
        /// particle more layer candidates than its list holds (cloth::LAYER_LIST_CAPACITY).
        pub hash_overflow: u32,
        /// Substep count at the latest check (where `max_speed`'s interval starts).
        pub last_check_step: u32,
        /// `max_strain` leaving out the edges at the grip: those with an end within
        /// `InstanceParams::grip_zone` of the effector's centre while it is in play (a 4 mm grid cannot wrap
        /// the 3 mm sphere, so they stretch while it pushes, and relax once it lifts).
        pub max_strain_off_grip: f32,
        pub _pad2: u32,
    }
}

gpu_struct! {
    /// Per-instance values of the current substep that every particle would otherwise recompute
    /// (the effector's path has four phases): written once per cloth by the `step_motion`
    /// kernel, read by the constraint kernels, `collide` and `effector` (solve.wgsl).
    pub struct StepMotion {
        /// Effector centre at the start of the substep, m.
        pub c0_x: f32,
        pub c0_y: f32,
        pub c0_z: f32,
        /// Effector centre at the end of the substep, m, and 1 while it is in play.
        pub c1_x: f32,
        pub c1_y: f32,
        pub c1_z: f32,
        pub c1_active: f32,
        /// Time at the end of the substep, s.
        pub t_next: f32,
        /// This substep's length, s.
        pub dt: f32,
        /// 1 once the effector has lifted clear (compression turns soft, substeps `settle_dt` long).
        pub settling: u32,
        pub _pad1: f32,
        pub _pad2: f32,
    }
}

gpu_struct! {
    /// Per-dispatch values, read through a dynamic offset into a uniform buffer.
    pub struct StepUniform {
        /// Substeps completed before this dispatch.
        pub step: u32,
        /// Substep length while the effector is in play, s (settling ones are
        /// `InstanceParams::settle_dt`).
        pub dt: f32,
        /// Cloths in the running list (`running` in the shaders): those not yet done when this submission began.
        pub running: u32,
        /// 1 on substeps that rebuild the hash grid and resolve self-collisions.
        pub collide: u32,
    }
}

gpu_struct! {
    /// How the constraint kernel sweeps: passes in the pass buffer, sweeps per substep, and the
    /// stretch relaxation's sweeps once the cloths are done.
    pub struct SolveUniform {
        pub passes: u32,
        pub iterations: u32,
        pub relax_iterations: u32,
        pub _pad1: u32,
    }
}

gpu_struct! {
    /// One constraint pass: a slice of the edge buffer, its kind, and (stretch and bending)
    /// whether its edges run along y.
    pub struct PassUniform {
        pub offset: u32,
        pub count: u32,
        pub kind: u32,
        pub along_y: u32,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn structs_are_whole_vec4s_and_wgsl_lists_every_field() {
        assert_eq!(std::mem::size_of::<InstanceParams>() % 16, 0);
        assert_eq!(std::mem::size_of::<InstanceState>() % 16, 0);
        assert_eq!(std::mem::size_of::<StepUniform>(), 16);
        let w = InstanceParams::wgsl();
        assert_eq!(w.matches(": f32").count() * 4, std::mem::size_of::<InstanceParams>());
        assert!(w.starts_with("struct InstanceParams {"));
    }
}
