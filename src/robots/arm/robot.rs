//! `impl Robot` for the arm: its stages, report, trace and recording.

use super::*;

impl Robot for ArmModel {
    type State = ArmState;
    type Scratch = ArmScratch;

    fn name(&self) -> &str {
        &self.name
    }

    fn camera(&self) -> Option<&CameraModel> {
        self.camera.as_ref()
    }

    fn perception(&self) -> &Perception {
        &self.perception
    }

    fn spawn(&self, world: &mut SimWorld, index: usize, seed: u64) -> Result<ArmState, Error> {
        initial_state(world, self, index, seed)
    }

    /// Only an arm that scans takes frames.
    fn positive_classes(&self) -> &[u8] {
        &self.positive_classes
    }

    fn camera_on_demand(&self) -> bool {
        true
    }

    fn scratch(&self, _state: &ArmState) -> Result<Option<ArmScratch>, Error> {
        match (&self.camera, &self.scan) {
            (Some(c), Some(_)) => Ok(Some(ArmScratch {
                out: CameraOutput::new(c, &self.perception)?,
            })),
            _ => Ok(None),
        }
    }

    fn wants_frame(&self, state: &ArmState, _n: u64) -> bool {
        state.scan.as_ref().is_some_and(|s| s.wants_frame)
    }

    /// The scan asks for a frame once the arm has settled at a view; the camera's true
    /// mount (with the hand-eye error) takes it, perception assumes the nominal one.
    fn capture(
        &self,
        state: &mut ArmState,
        scratch: &mut ArmScratch,
        shooter: &mut Shooter<'_>,
        world: &SimWorld,
        _n: u64,
    ) -> Result<(), Error> {
        let (Some(camera), Some(plan), Some(scan)) =
            (&self.camera, &self.scan, state.scan.as_mut())
        else {
            return Ok(());
        };
        if !scan.wants_frame {
            return Ok(());
        }
        let base_from_flange = state.panda.flange_pose(world);
        let world_from_camera =
            self.world_from_base * base_from_flange * scan.true_flange_from_camera;
        scan.believed_base_from_camera = base_from_flange * plan.flange_from_camera;
        shooter.shoot(
            camera,
            world_from_camera,
            &mut scratch.out,
            &mut state.camera_rng,
        )?;
        scan.wants_frame = false;
        scan.frame_ready = true;
        Ok(())
    }

    fn perceive(
        &self,
        state: &mut ArmState,
        scratch: &mut ArmScratch,
        _ctx: &StepContext<'_>,
    ) -> Result<(), Error> {
        if let (Some(plan), Some(scan)) = (&self.scan, state.scan.as_mut())
            && scan.frame_ready
        {
            scan::take_frame(
                plan,
                scan,
                &mut scratch.out,
                &self.positive_classes,
                &state.truth,
                &mut state.camera_rng,
            )?;
        }
        Ok(())
    }

    fn plan(&self, state: &mut ArmState, _scratch: Option<&mut ArmScratch>, ctx: &StepContext<'_>) {
        plan(self, state, ctx.t_secs());
    }

    fn control(
        &self,
        state: &mut ArmState,
        _scratch: Option<&mut ArmScratch>,
        world: &SimWorld,
        ctx: &StepContext<'_>,
    ) -> Result<(), String> {
        control(self, state, world, ctx.n, ctx.dt_secs)
    }

    fn wants_command(&self, state: &ArmState, n: u64) -> bool {
        self.external_period.is_some_and(|p| n.is_multiple_of(p))
            && state.status == TaskStatus::Running
            && state.scan.as_ref().is_none_or(|s| s.done())
    }

    fn set_command(&self, state: &mut ArmState, command: &Command) -> Result<(), String> {
        if self.external_period.is_none() {
            return Err(format!(
                "robot '{}': its controller is not External, so it takes no commands",
                self.name
            ));
        }
        match command {
            Command::ArmTwist { .. } => {
                state.external = Some(*command);
                Ok(())
            }
            other => Err(format!(
                "robot '{}' is an arm: it takes ArmTwist, not {other:?}",
                self.name
            )),
        }
    }

    fn actuate(&self, state: &mut ArmState, world: &mut SimWorld, _ctx: &StepContext<'_>) {
        actuate(state, world);
    }

    fn evaluate(&self, state: &mut ArmState, world: &SimWorld, ctx: &StepContext<'_>) {
        evaluate(self, state, world, ctx.n, ctx.dt_secs);
    }

    fn status<'s>(&self, state: &'s ArmState) -> &'s TaskStatus {
        &state.status
    }

    fn report(&self, state: &ArmState, _world: &SimWorld) -> RobotReport {
        task_report(&state.status, "every hole filled", metrics(state))
    }

    /// The scan's registration (inside plan): wall time, so here and not among the
    /// metrics, which stay bit-identical between runs.
    fn wall_timings(&self, state: &ArmState) -> Vec<(String, f64)> {
        state
            .scan
            .as_ref()
            .map(|s| s.result.registration_wall_secs)
            .filter(|&secs| secs > 0.0)
            .map(|secs| vec![(format!("{}/registration", self.name), secs)])
            .unwrap_or_default()
    }

    fn trace_columns(&self) -> &'static [&'static str] {
        &TRACE_COLUMNS
    }

    fn trace_values(&self, state: &ArmState, world: &SimWorld, out: &mut Vec<f64>) {
        out.extend(trace_values(state, world));
    }

    fn body_pose(&self, state: &ArmState, world: &SimWorld) -> Option<Isometry3<f64>> {
        Some(self.world_from_base * state.panda.flange_pose(world))
    }

    fn command_json(&self, state: &ArmState) -> serde_json::Value {
        serde_json::json!({ "q_cmd_rad": state.q_cmd, "qd_cmd_radps": state.qd_cmd })
    }

    fn metrics_json(&self, state: &ArmState) -> serde_json::Value {
        let m = &state.metrics;
        serde_json::json!({
            "holes_done": m.holes.len(),
            "contact_force_peak_n": m.contact_force_peak_n,
        })
    }

    /// The flange's velocity is the kinematic model's Jacobian times the joint velocities.
    fn observation(&self, state: &ArmState, world: &SimWorld) -> Observation {
        let q = state.panda.joint_positions(world);
        let qd = state.panda.joint_velocities(world);
        let twist = self.ik.model.jacobian(&JointVector::from(q)) * JointVector::from(qd);
        let wrench = state.panda.wrist_wrench(world);
        let (f, t) = (wrench.force_n, wrench.torque_nm);
        Observation {
            pose: Observation::pose_of(&state.panda.flange_pose(world)),
            velocity: std::array::from_fn(|i| twist[i]),
            joints: q.iter().chain(&qd).copied().collect(),
            wrench: [f.x, f.y, f.z, t.x, t.y, t.z],
        }
    }

    fn time_limit_steps(&self) -> u64 {
        self.time_limit_steps
    }
}
