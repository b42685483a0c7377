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

    fn perception(&self) -> &Perception {
        &self.perception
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
        match ctx.road {
            Some(road) => control(self, state, scratch, world, road, ctx.n, ctx.dt_secs),
            None => Ok(()),
        }
    }

    fn wants_command(&self, state: &QuadState, n: u64) -> bool {
        self.external
            && state.status == TaskStatus::Running
            && (state.phase == Phase::Following
                || (state.phase == Phase::TakingOff
                    && matches!(state.stack.mode(), FlightMode::Hold { .. })))
            && n.is_multiple_of(self.guidance_period)
    }

    fn set_command(&self, state: &mut QuadState, command: &Command) -> Result<(), String> {
        if !self.external {
            return Err(format!(
                "robot '{}': its controller is not External, so it takes no commands",
                self.name
            ));
        }
        match command {
            Command::QuadVelocity { .. } | Command::QuadPosition { .. } => {
                state.external = Some(*command);
                Ok(())
            }
            other => Err(format!(
                "robot '{}' is a quadrotor: it takes QuadVelocity or QuadPosition, not {other:?}",
                self.name
            )),
        }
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

    fn observation(&self, state: &QuadState, world: &SimWorld) -> Observation {
        let s = state.body.state(world);
        let pose = Isometry3::from_parts(s.position_m.into(), s.attitude);
        let w = s.attitude * s.body_rate_radps;
        let v = s.velocity_mps;
        Observation {
            pose: Observation::pose_of(&pose),
            velocity: [v.x, v.y, v.z, w.x, w.y, w.z],
            joints: state.motors.to_vec(),
            wrench: [0.0; 6],
        }
    }

    fn time_limit_steps(&self) -> u64 {
        self.time_limit_steps
    }
}
