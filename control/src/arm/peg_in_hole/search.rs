//! The two search modes of [`PegPhase::Search`]: the paper's Lissajous slide and the
//! touch-down spiral (module docs of [`super`]).

use nalgebra::{Vector2, Vector3};

use super::{PegInHoleController, PegPhase, TOUCH_LIFT_TIMEOUT_SECS, TouchStage};

impl PegInHoleController {
    /// [`SearchMode::Slide`]: one tick of the Lissajous search; whether the hole is found.
    pub(super) fn slide_search(
        &mut self,
        tip: Vector3<f64>,
        force: &Vector3<f64>,
        dt_secs: f64,
    ) -> bool {
        let depth_m = self.contact_height_m - tip.z;
        if self.dwell_left_secs > 0.0 {
            self.dwell_left_secs -= dt_secs;
        } else if depth_m > self.params.dip_m {
            self.dwell_left_secs = self.params.dwell_secs;
        } else {
            self.pattern_secs += dt_secs;
        }
        let pattern = self.params.search.offset_at(self.pattern_secs);
        self.comply(force, self.params.press_force_n, dt_secs, pattern);
        tip.z < self.contact_height_m - self.params.hole_found_drop_m
    }

    /// Touch point `k` of the sunflower spiral (hole frame xy, metres): `r = s sqrt(k /
    /// pi)`, `theta = k * golden angle`, one point per `s^2` of area, so no spot of the
    /// disc is further than about `0.6 s` from a point.
    pub(super) fn touch_point(&self, k: usize) -> Vector2<f64> {
        const GOLDEN_ANGLE_RAD: f64 = 2.399_963_229_728_653;
        let s = self.params.touch_spacing_m.max(1e-5);
        let per_round = ((self.params.touch_radius_m / s).powi(2) * std::f64::consts::PI)
            .ceil()
            .max(1.0) as usize;
        let round = k / per_round;
        let j = k % per_round;
        let r = s * (j as f64 / std::f64::consts::PI).sqrt();
        let theta = j as f64 * GOLDEN_ANGLE_RAD + round as f64 * 0.5 * GOLDEN_ANGLE_RAD;
        Vector2::new(r * theta.cos(), r * theta.sin())
    }

    /// [`SearchMode::Touch`]: one tick of the touch-down search; whether the hole is found.
    pub(super) fn touch_search(
        &mut self,
        tip: Vector3<f64>,
        force: &Vector3<f64>,
        dt_secs: f64,
        now: f64,
    ) -> bool {
        let p = &self.params;
        let surface = self.contact_height_m;
        let sunk = tip.z < surface - p.hole_found_drop_m;
        let stage_secs = now - self.touch_stage_start_secs;
        let target = self.touch_point(self.touch_index);
        match self.touch_stage {
            TouchStage::Lift => {
                let z_up = surface + p.touch_lift_m;
                self.tip_cmd.z = (self.tip_cmd.z + p.descend_speed_mps * dt_secs).min(z_up);
                // Straight up, laterally where the tip is: a peg caught on the rim comes
                // free when nothing pushes it sideways.
                let follow = (dt_secs / p.insert_follow_secs.max(dt_secs)).min(1.0);
                let xy = self.tip_cmd.xy() + (tip.xy() - self.tip_cmd.xy()) * follow;
                self.tip_cmd.x = xy.x;
                self.tip_cmd.y = xy.y;
                let up = self.tip_cmd.z >= z_up && tip.z > surface;
                if up || stage_secs > TOUCH_LIFT_TIMEOUT_SECS {
                    self.set_touch_stage(TouchStage::Move, now);
                }
                false
            }
            TouchStage::Move => {
                let to = target - self.tip_cmd.xy();
                let step = p.touch_move_speed_mps * dt_secs;
                if to.norm() <= step {
                    self.tip_cmd.x = target.x;
                    self.tip_cmd.y = target.y;
                    self.set_touch_stage(TouchStage::Descend, now);
                } else {
                    let d = to * (step / to.norm());
                    self.tip_cmd.x += d.x;
                    self.tip_cmd.y += d.y;
                }
                false
            }
            TouchStage::Descend => {
                self.tip_cmd.z -= p.descend_speed_mps * dt_secs;
                if force.z > p.contact_force_n {
                    self.axial_base_m = self.tip_cmd.z;
                    self.lateral_ref = target;
                    self.axial.reset();
                    self.reset_lateral(PegPhase::Search);
                    self.set_touch_stage(TouchStage::Press, now);
                }
                sunk
            }
            TouchStage::Press => {
                let press = p.press_force_n;
                // A touch ends once the surface has held the press for `touch_press_secs`.
                // A peg that meets no resistance is sinking into the hole (the axial
                // admittance lowers it at ~1 mm/s): keep pressing, up to four times as
                // long, rather than lift it out a fraction of a millimetre short of the
                // drop (measured: 1 in 10 holes lost that way at estimates within 1 mm).
                let resisted = force.z > 0.5 * press;
                let done = (stage_secs > p.touch_press_secs && resisted)
                    || stage_secs > 4.0 * p.touch_press_secs;
                self.comply(force, press, dt_secs, Vector2::zeros());
                if sunk {
                    return true;
                }
                if done {
                    if resisted {
                        // The surface held the press: where the tip rests is a sample of
                        // its height (not the contact instant, which an impact spike can
                        // report early).
                        let cap = self.params.surface_above_estimate_m;
                        self.contact_height_m = surface.max(tip.z.min(cap));
                    }
                    self.touch_index += 1;
                    self.set_touch_stage(TouchStage::Lift, now);
                }
                false
            }
        }
    }

    pub(super) fn set_touch_stage(&mut self, stage: TouchStage, now: f64) {
        self.touch_stage = stage;
        self.touch_stage_start_secs = now;
    }
}
