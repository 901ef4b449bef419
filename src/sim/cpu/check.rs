//! The periodic check on the CPU: speed, strain and penetration measurements, and the settle
//! decision (`check.wgsl`).

use super::{effector_at, rest_height, v3};
use crate::cloth::{EFFECTOR_RADIUS, GRID_N, PARTICLES};
use crate::sim::layout::{InstanceParams, InstanceState};
use crate::sim::model::*;
use crate::sim::scenario::{self, settle_step, step_time};
use glam::Vec3;

/// What a check measures over one instance.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CheckStats {
    pub non_finite: bool,
    pub max_speed: f32,
    pub max_strain: f32,
    pub max_strain_off_grip: f32,
    pub max_ground_penetration: f32,
    pub max_effector_penetration: f32,
}

fn is_finite_vec(p: [f32; 4]) -> bool {
    p.iter().all(|c| c.is_finite() && c.abs() < FINITE_LIMIT)
}

/// Measures one instance after `step` substeps (mirrors `check` in `src/sim/gpu/check.wgsl`).
/// `anchor` holds its positions at the previous check, `elapsed` the time since then, s.
pub fn check_stats(
    prm: &InstanceParams,
    x: &[[f32; 4]],
    v: &[[f32; 4]],
    anchor: &[[f32; 4]],
    elapsed: f32,
    step: u32,
    dt: f32,
) -> CheckStats {
    let mut s = CheckStats::default();
    let (c, active) = effector_at(prm, step_time(prm, settle_step(prm, dt), step, dt));
    for p in 0..PARTICLES {
        let (xp, vp) = (x[p as usize], v[p as usize]);
        if !is_finite_vec(xp) || !is_finite_vec(vp) {
            s.non_finite = true;
            continue;
        }
        let xi = v3(xp);
        s.max_speed = s.max_speed.max((xi - v3(anchor[p as usize])).length() / elapsed);
        let (i, j) = (p % GRID_N, p / GRID_N);
        let at_grip = |y: Vec3| active && ((xi - c).length() < prm.grip_zone || (y - c).length() < prm.grip_zone);
        for (more, o, rest) in [(i + 1 < GRID_N, p + 1, prm.cell_x), (j + 1 < GRID_N, p + GRID_N, prm.cell_y)] {
            if more {
                let y = v3(x[o as usize]);
                let strain = (xi - y).length() / rest - 1.0;
                s.max_strain = s.max_strain.max(strain);
                if !at_grip(y) {
                    s.max_strain_off_grip = s.max_strain_off_grip.max(strain);
                }
            }
        }
        s.max_ground_penetration = s.max_ground_penetration.max(rest_height(prm, p) - xi.z);
        if active {
            s.max_effector_penetration =
                s.max_effector_penetration.max(EFFECTOR_RADIUS + prm.thickness - (xi - c).length());
        }
    }
    s
}

/// Folds a check into the instance's state and decides whether it is done (mirrors the GPU).
pub fn apply_check(prm: &InstanceParams, st: &mut InstanceState, s: &CheckStats, step: u32, dt: f32) {
    if st.done != 0 {
        return;
    }
    st.max_speed = s.max_speed;
    st.last_check_step = step;
    st.max_strain = st.max_strain.max(s.max_strain);
    st.max_strain_off_grip = st.max_strain_off_grip.max(s.max_strain_off_grip);
    st.max_ground_penetration = st.max_ground_penetration.max(s.max_ground_penetration);
    st.max_effector_penetration = st.max_effector_penetration.max(s.max_effector_penetration);
    let t = step_time(prm, settle_step(prm, dt), step, dt);
    let t_settle = scenario::settle_start(prm);
    if s.non_finite {
        st.non_finite = 1;
        st.done = 1;
    } else if t >= t_settle && s.max_speed < prm.settle_speed {
        st.done = 1;
        st.settled = 1;
    } else if t >= t_settle + prm.t_settle_max {
        st.done = 1;
    }
    if st.done != 0 {
        st.done_step = step;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::SimConfig;

    /// The settle test reads displacement since the previous check, not the last velocity.
    #[test]
    fn settle_speed_is_displacement_over_the_check_interval() {
        let cfg = SimConfig::default();
        let (_, params) = cfg.reference_batch(1, 0..1);
        let prm = &params[0];
        let x = crate::sim::initial_positions(prm);
        let fast = vec![[0.5, 0.0, 0.0, 0.0]; x.len()];
        // Just after the lift, well before the settle cap.
        let dt = cfg.dt;
        let step = (crate::sim::scenario::settle_start(prm) / dt) as u32 + 16;
        // Jittering in place: fast velocities, no displacement since the last check.
        let still = check_stats(prm, &x, &fast, &x, 8.0 * dt, step, dt);
        assert_eq!(still.max_speed, 0.0);
        // One particle 2 mm away from where it was 8 ms ago: 0.25 m/s.
        let mut moved = x.clone();
        moved[100][1] += 0.002;
        let s = check_stats(prm, &moved, &fast, &x, 8.0 * dt, step, dt);
        assert!((s.max_speed - 0.25).abs() < 1e-3, "{}", s.max_speed);
        // Past the lift, the first decides "settled", the second does not.
        let mut st = InstanceState::default();
        apply_check(prm, &mut st, &still, step, dt);
        assert_eq!((st.done, st.settled, st.last_check_step), (1, 1, step));
        let mut st = InstanceState::default();
        apply_check(prm, &mut st, &s, step, dt);
        assert_eq!((st.done, st.settled, st.last_check_step), (0, 0, step));
    }

    /// Edges with an end within the cloth's grip zone of the effector count in `max_strain` only; edges
    /// elsewhere in both, and once the effector has lifted every edge is off the grip.
    #[test]
    fn strain_at_the_grip_is_told_apart() {
        let cfg = SimConfig::default();
        let (_, params) = cfg.reference_batch(1, 0..1);
        let prm = &params[0];
        let dt = cfg.dt;
        let x = crate::sim::initial_positions(prm);
        // Halfway through the push.
        let step = ((prm.t_descend + 0.5 * prm.t_push) / dt) as u32;
        let (c, active) = effector_at(prm, step_time(prm, settle_step(prm, dt), step, dt));
        assert!(active);
        let nearest = (0..PARTICLES)
            .min_by(|&a, &b| (v3(x[a as usize]) - c).length().total_cmp(&(v3(x[b as usize]) - c).length()))
            .unwrap();
        let mut at_grip = x.clone();
        at_grip[nearest as usize][0] += 0.002;
        let s = check_stats(prm, &at_grip, &x, &x, 8.0 * dt, step, dt);
        assert!(s.max_strain > 0.4 && s.max_strain_off_grip < 1e-3, "{s:?}");
        let mut far = at_grip.clone();
        far[PARTICLES as usize - 1][0] += 0.001;
        let s = check_stats(prm, &far, &x, &x, 8.0 * dt, step, dt);
        assert!(s.max_strain > 0.4 && (s.max_strain_off_grip - 0.25).abs() < 1e-3, "{s:?}");
        let lifted = (crate::sim::scenario::settle_start(prm) / dt) as u32 + 16;
        let s = check_stats(prm, &at_grip, &x, &x, 8.0 * dt, lifted, dt);
        assert_eq!(s.max_strain, s.max_strain_off_grip);
    }
}
