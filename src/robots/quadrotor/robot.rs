//! `impl Robot` for the quadrotor: its stages, report, trace and recording.

use super::*;

impl Robot for QuadrotorModel {
    type State = QuadState;
    type Scratch = QuadScratch;

    fn name(&self) -> &str {
        &self.name
    }

    fn camera(&self) -> Option<&CameraModel> {
        Some(&self.camera)
    }

    fn spawn(&self, world: &mut SimWorld, index: usize, seed: u64) -> Result<QuadState, Error> {
        initial_state(world, self, index, seed)
    }

    fn positive_classes(&self) -> &[u8] {
        &self.positive_classes
    }

    fn scratch(&self, _state: &QuadState) -> Result<Option<QuadScratch>, Error> {
        Ok(Some(QuadScratch {
            out: CameraOutput::new(&self.camera, &self.perception)?,
        }))
    }

    fn wants_frame(&self, _state: &QuadState, n: u64) -> bool {
        n.is_multiple_of(self.camera.period)
    }

    fn capture(
        &self,
        state: &mut QuadState,
        scratch: &mut QuadScratch,
        shooter: &mut Shooter<'_>,
        world: &SimWorld,
        n: u64,
    ) -> Result<(), Error> {
        if !n.is_multiple_of(self.camera.period) {
            return Ok(());
        }
        let world_from_body = state.body.pose(world).unwrap_or_else(Isometry3::identity);
        shooter.shoot(
            &self.camera,
            mounted(&self.camera, world_from_body),
            &mut scratch.out,
            &mut state.camera_rng,
        )?;
        state.metrics.camera_frames += 1;
        Ok(())
    }

    fn perceive(
        &self,
        state: &mut QuadState,
        scratch: &mut QuadScratch,
        ctx: &StepContext<'_>,
    ) -> Result<(), Error> {
        if !ctx.n.is_multiple_of(self.camera.period) {
            return Ok(());
        }
        if let Some(iou) = scratch.out.segment(&self.positive_classes)? {
            state.metrics.mask_iou_sum += iou;
            state.metrics.mask_frames += 1;
        }
        Ok(())
    }

    fn control(
        &self,
        state: &mut QuadState,
        scratch: Option<&mut QuadScratch>,
        world: &SimWorld,
        ctx: &StepContext<'_>,
    ) -> Result<(), String> {
        if let Some(road) = ctx.road {
            control(self, state, scratch, world, road, ctx.n, ctx.dt_secs);
        }
        Ok(())
    }

    fn actuate(&self, state: &mut QuadState, world: &mut SimWorld, ctx: &StepContext<'_>) {
        actuate(state, world, ctx.t_secs(), ctx.dt_secs);
    }

    fn evaluate(&self, state: &mut QuadState, world: &SimWorld, ctx: &StepContext<'_>) {
        if let Some(road) = ctx.road {
            evaluate(self, state, world, road, ctx.n, ctx.dt_secs);
        }
    }

    fn status<'s>(&self, state: &'s QuadState) -> &'s TaskStatus {
        &state.status
    }

    fn report(&self, state: &QuadState, _world: &SimWorld) -> RobotReport {
        task_report(&state.status, "flew its stretch of road", metrics(state))
    }

    fn trace_columns(&self) -> &'static [&'static str] {
        &TRACE_COLUMNS
    }

    fn trace_values(&self, state: &QuadState, world: &SimWorld, out: &mut Vec<f64>) {
        out.extend(trace_values(state, world));
    }

    fn body_pose(&self, state: &QuadState, world: &SimWorld) -> Option<Isometry3<f64>> {
        state.body.pose(world)
    }

    fn command_json(&self, state: &QuadState) -> serde_json::Value {
        serde_json::json!({ "motors": state.motors })
    }

    fn metrics_json(&self, state: &QuadState) -> serde_json::Value {
        let m = &state.metrics;
        serde_json::json!({
            "along_road_m": m.along_m,
            "path_length_m": m.path_length_m,
            "cross_track_max_m": m.cross_track_max_m,
            "no_road_frames": m.no_road_frames,
        })
    }
}
