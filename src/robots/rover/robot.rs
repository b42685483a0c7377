//! `impl Robot` for the rover: its stages, report, trace and recording.

use super::*;

impl Robot for RoverModel {
    type State = RoverState;
    type Scratch = RoverScratch;

    fn name(&self) -> &str {
        &self.name
    }

    fn camera(&self) -> Option<&CameraModel> {
        self.camera.as_ref()
    }

    fn perception(&self) -> &Perception {
        &self.perception
    }

    /// The reference path is measured when the robot spawns, on the static world: its
    /// probe ignores every robot's colliders.
    fn spawn(&self, world: &mut SimWorld, index: usize, seed: u64) -> Result<RoverState, Error> {
        let optimal = optimal::optimal_path_length_m(world, self);
        let nav = match &self.controller {
            Controller::Navigation(n) => Some(NavState::new(n)?),
            Controller::GoToGoal(_) | Controller::External => None,
        };
        let mut body = DiffDriveRobot::spawn(world, &self.params, &self.name, index, self.start);
        let mut encoder =
            encoders::EncoderState::new(&self.encoders, &self.odometry_geometry, &self.name, seed);
        let encoders = encoder.read(body.read_encoders(world));
        let mut odometry = Odometry::new(self.start);
        odometry.update_with(
            encoders,
            encoder.believed_radii_m,
            encoder.believed_track_width_m,
        );
        let visual = matches!(&self.controller, Controller::Navigation(n)
            if n.tuning.localization == crate::scenario::Localization::VisualOdometry)
        .then(|| visual::VisualOdometryState::new(self.start, odometry.pose));
        Ok(RoverState {
            body,
            index,
            encoders,
            encoder,
            odometry,
            ground_truth: self.start,
            controller: GoToGoalState::default(),
            held_velocity: VelocityCommand::default(),
            held_wheels: WheelCommand::default(),
            ramp: WheelRamp::default(),
            metrics: RoverMetrics {
                optimal_path_length_m: optimal,
                ..RoverMetrics::default()
            },
            status: TaskStatus::Running,
            camera_rng: crate::rng::stream(seed, &format!("camera/{}", self.name)),
            nav,
            external: None,
            visual,
        })
    }

    fn positive_classes(&self) -> &[u8] {
        &self.positive_classes
    }

    fn scratch(&self, state: &RoverState) -> Result<Option<RoverScratch>, Error> {
        let Some(camera) = &self.camera else {
            return Ok(None);
        };
        let nav = match (&self.controller, &state.nav) {
            (Controller::Navigation(n), Some(nav_state)) => {
                Some(NavScratch::new(self, n, nav_state)?)
            }
            _ => None,
        };
        Ok(Some(RoverScratch {
            out: CameraOutput::new(camera, &self.perception)?,
            nav,
        }))
    }

    fn wants_frame(&self, _state: &RoverState, n: u64) -> bool {
        self.camera
            .as_ref()
            .is_some_and(|c| n.is_multiple_of(c.period))
    }

    fn capture(
        &self,
        state: &mut RoverState,
        scratch: &mut RoverScratch,
        shooter: &mut Shooter<'_>,
        world: &SimWorld,
        n: u64,
    ) -> Result<(), Error> {
        let Some(camera) = &self.camera else {
            return Ok(());
        };
        if !n.is_multiple_of(camera.period) {
            return Ok(());
        }
        let world_from_body = world
            .body_pose(state.body.chassis)
            .unwrap_or_else(Isometry3::identity);
        shooter.shoot(
            camera,
            mounted(camera, world_from_body),
            &mut scratch.out,
            &mut state.camera_rng,
        )?;
        state.metrics.camera_frames += 1;
        Ok(())
    }

    fn wants_command(&self, state: &RoverState, n: u64) -> bool {
        matches!(self.controller, Controller::External)
            && state.status == TaskStatus::Running
            && n.is_multiple_of(self.control_period)
    }

    fn set_command(&self, state: &mut RoverState, command: &Command) -> Result<(), String> {
        if !matches!(self.controller, Controller::External) {
            return Err(format!(
                "robot '{}': its controller is not External, so it takes no commands",
                self.name
            ));
        }
        match command {
            Command::Velocity { .. } | Command::Wheels { .. } => {
                state.external = Some(*command);
                Ok(())
            }
            other => Err(format!(
                "robot '{}' is a wheeled robot: it takes Velocity or Wheels, not {other:?}",
                self.name
            )),
        }
    }

    fn sense(&self, state: &mut RoverState, world: &SimWorld) {
        state.encoders = state.encoder.read(state.body.read_encoders(world));
        state.odometry.update_with(
            state.encoders,
            state.encoder.believed_radii_m,
            state.encoder.believed_track_width_m,
        );
        state.ground_truth = state.body.pose2(world);
    }

    /// The mask (scored against the labels with a model) at the camera's rate, fused into
    /// the map by robots running the navigation pipeline.
    fn perceive(
        &self,
        state: &mut RoverState,
        scratch: &mut RoverScratch,
        ctx: &StepContext<'_>,
    ) -> Result<(), Error> {
        if !self.wants_frame(state, ctx.n) {
            return Ok(());
        }
        if let Some(iou) = scratch.out.segment(&self.positive_classes)? {
            state.metrics.mask_iou_sum += iou;
            state.metrics.mask_frames += 1;
        }
        if let (Some(vo), Some(nav_scratch)) = (state.visual.as_mut(), scratch.nav.as_ref()) {
            vo.update(
                &nav_scratch.orb,
                &nav_scratch.motion,
                &scratch.out.frame.color_rgba,
                &scratch.out.floor,
                visual::GroundMaps {
                    to_pixel: &nav_scratch.ground_to_pixel,
                    from_pixel: &nav_scratch.ground_from_pixel,
                },
                state.odometry.pose,
                state.encoder.believed_track_width_m,
            );
        }
        let pose = self.navigation_pose(state);
        if let (Controller::Navigation(nav), Some(nav_state), Some(nav_scratch)) =
            (&self.controller, state.nav.as_mut(), scratch.nav.as_mut())
        {
            navigation::map_frame(nav, nav_state, nav_scratch, &scratch.out.floor, pose)?;
        }
        Ok(())
    }

    /// Global planning at the planner rate, and whenever the local planner asks.
    fn plan(
        &self,
        state: &mut RoverState,
        scratch: Option<&mut RoverScratch>,
        ctx: &StepContext<'_>,
    ) {
        if state.status != TaskStatus::Running {
            return;
        }
        let pose = self.navigation_pose(state);
        if let Some((nav, nav_state, nav_scratch)) = self.navigation(state, scratch)
            && (ctx.n.is_multiple_of(nav.plan_period) || nav_state.replan)
        {
            navigation::plan(
                nav,
                self.goal_m,
                self.goal_radius_m,
                nav_state,
                nav_scratch,
                pose,
                ctx.t_secs(),
            );
        }
    }

    fn control(
        &self,
        state: &mut RoverState,
        scratch: Option<&mut RoverScratch>,
        _world: &SimWorld,
        ctx: &StepContext<'_>,
    ) -> Result<(), String> {
        if !ctx.n.is_multiple_of(self.control_period) {
            return Ok(());
        }
        let (pose, held) = (self.navigation_pose(state), state.held_velocity);
        let geometry = self.params.geometry();
        let mut wheels = None;
        let cmd = if state.status != TaskStatus::Running {
            VelocityCommand::default()
        } else {
            match &self.controller {
                Controller::External => match state.external.take() {
                    Some(Command::Wheels {
                        left_radps,
                        right_radps,
                    }) => {
                        let max = geometry.max_wheel_speed_radps;
                        let w = WheelCommand {
                            left_radps: left_radps.clamp(-max, max),
                            right_radps: right_radps.clamp(-max, max),
                        };
                        wheels = Some(w);
                        geometry.body_velocity(w)
                    }
                    Some(Command::Velocity {
                        linear_mps,
                        angular_radps,
                    }) => VelocityCommand {
                        linear_mps,
                        angular_radps,
                    },
                    _ => return Err(no_command(&self.name, ctx.t_secs())),
                },
                Controller::GoToGoal(g) => g.command(&mut state.controller, pose),
                Controller::Navigation(_) => match self.navigation(state, scratch) {
                    Some((nav, nav_state, nav_scratch)) => {
                        navigation::control(nav, nav_state, nav_scratch, pose, held)
                    }
                    None => VelocityCommand::default(),
                },
            }
        };
        if !(cmd.linear_mps.is_finite() && cmd.angular_radps.is_finite()) {
            return Err(format!(
                "diverged: robot '{}' controller output is not finite at t={:.3} s",
                self.name,
                ctx.t_secs()
            ));
        }
        state.held_velocity = cmd;
        state.held_wheels = wheels.unwrap_or_else(|| geometry.wheel_command(cmd));
        Ok(())
    }

    fn actuate(&self, state: &mut RoverState, world: &mut SimWorld, ctx: &StepContext<'_>) {
        let wheels = state.ramp.update(
            state.held_wheels,
            self.params.max_wheel_accel_radps2,
            ctx.dt_secs,
        );
        state
            .body
            .set_wheel_speeds(world, wheels, self.params.motor_gain);
    }

    /// Ground-truth clearance (any of the robot's colliders), sampled at the controller
    /// rate (`ctx.n` is the step the tick ran at).
    fn measure(&self, state: &mut RoverState, world: &SimWorld, ctx: &StepContext<'_>) {
        if !ctx.n.is_multiple_of(self.control_period) {
            return;
        }
        let chassis = state.body.colliders[0];
        let me = state.index;
        let d = world.min_distance(chassis, |t| {
            t.robot != Some(me) && t.class != SemanticClass::Floor
        });
        if let Some(d) = d {
            let m = &mut state.metrics.min_clearance_m;
            *m = Some(m.map_or(d, |old| old.min(d)));
        }
    }

    fn evaluate(&self, state: &mut RoverState, world: &SimWorld, ctx: &StepContext<'_>) {
        let t = ctx.t_secs();
        let pose = state.body.pose2(world);
        let before = state.ground_truth;
        state.metrics.path_length_m += pose.distance_to(&before);
        state.ground_truth = pose;

        let me = state.index;
        let mut touching: Vec<String> = state
            .body
            .colliders
            .iter()
            .flat_map(|c| world.touching(*c))
            .filter(|tag| tag.robot != Some(me) && tag.class != SemanticClass::Floor)
            .map(|tag| tag.name.clone())
            .collect();
        touching.sort();
        touching.dedup();
        for name in &touching {
            if state.metrics.touching.binary_search(name).is_err() {
                state.metrics.collisions += 1;
                if state.metrics.first_collision.is_none() {
                    state.metrics.first_collision = Some((name.clone(), t));
                    let at = self.navigation_pose(state);
                    state.metrics.collision_in_map = state.nav.as_ref().map(|nav| {
                        nav.map
                            .any_obstacle_within([at.x, at.y], super::COLLISION_MAP_RADIUS_M)
                    });
                }
            }
        }
        state.metrics.touching = touching;

        if state.status != TaskStatus::Running {
            return;
        }
        let [gx, gy] = self.goal_m;
        if (pose.x - gx).hypot(pose.y - gy) <= self.goal_radius_m {
            state.status = TaskStatus::Succeeded(t);
        } else if self.fail_on_collision && state.metrics.collisions > 0 {
            let (what, when) = state.metrics.first_collision.clone().unwrap_or_default();
            state.status = TaskStatus::Failed(format!("collided with '{what}' at t={when:.3} s"));
        } else if ctx.n >= self.time_limit_steps {
            state.status = TaskStatus::Failed(format!(
                "did not reach the goal within {:.3} s",
                self.time_limit_steps as f64 * ctx.dt_secs
            ));
        }
    }

    fn status<'s>(&self, state: &'s RoverState) -> &'s TaskStatus {
        &state.status
    }

    fn report(&self, state: &RoverState, world: &SimWorld) -> RobotReport {
        let mut m: BTreeMap<String, f64> = BTreeMap::new();
        m.insert("path_length_m".into(), state.metrics.path_length_m);
        m.insert("collisions".into(), state.metrics.collisions as f64);
        if self.camera.is_some() {
            m.insert("camera_frames".into(), state.metrics.camera_frames as f64);
        }
        if let Some(nav) = &state.nav {
            // Steering angle psi sampled at the control rate, delta_k = wrap(psi_k -
            // psi_(k-1)): binary-segnet-mobile-robot.txt bounds the largest |delta| (its
            // "steering-angle variation", < 0.2 rad), irdc-net-mobile-robot.txt < 0.05
            // rad. The same four statistics for the commanded angular velocity times the
            // control period follow. docs/scenario.md, "Metrics", defines each.
            for (prefix, st) in [
                ("steering_angle", nav.steering.stats()),
                ("steering_command", nav.command_steering.stats()),
            ] {
                m.insert(format!("{prefix}_max_change_rad"), st.max_abs_change_rad);
                m.insert(
                    format!("{prefix}_change_mean_abs_rad"),
                    st.mean_abs_change_rad,
                );
                m.insert(format!("{prefix}_change_std_rad"), st.std_rad);
                m.insert(format!("{prefix}_change_variance_rad2"), st.variance_rad2);
            }
            m.insert("global_plans".into(), nav.plans as f64);
            m.insert("failed_plans".into(), nav.failed_plans as f64);
            if matches!(&self.controller, Controller::Navigation(n) if n.tuning.clear_map_after_secs.is_some())
            {
                m.insert("map_clears".into(), nav.map_clears as f64);
            }
        }
        let gt = state.body.pose2(world);
        m.insert(
            "odometry_error_m".into(),
            gt.distance_to(&state.odometry.pose),
        );
        if let Some(vo) = &state.visual {
            m.insert(
                "visual_odometry_error_m".into(),
                gt.distance_to(&vo.pose(&state.odometry.pose)),
            );
            if vo.frames > 0 {
                m.insert(
                    "visual_odometry_tracked_fraction".into(),
                    vo.estimated_frames as f64 / vo.frames as f64,
                );
            }
        }
        m.insert(
            "distance_to_goal_m".into(),
            (gt.x - self.goal_m[0]).hypot(gt.y - self.goal_m[1]),
        );
        if let Some(mapped) = state.metrics.collision_in_map {
            m.insert("collision_in_map".into(), f64::from(u8::from(mapped)));
        }
        if let Some(d) = state.metrics.min_clearance_m {
            m.insert("min_clearance_m".into(), d);
        }
        if let Some(d) = state.metrics.optimal_path_length_m {
            m.insert("optimal_path_length_m".into(), d);
        }
        if state.metrics.mask_frames > 0 {
            m.insert(
                "mask_iou".into(),
                state.metrics.mask_iou_sum / state.metrics.mask_frames as f64,
            );
        }
        m.insert(
            "reached_goal".into(),
            f64::from(u8::from(matches!(state.status, TaskStatus::Succeeded(_)))),
        );
        let (outcome, reason) = match &state.status {
            TaskStatus::Succeeded(t) => {
                m.insert("time_to_goal_secs".into(), *t);
                (Outcome::Success, format!("goal reached at t={t:.3} s"))
            }
            TaskStatus::Failed(why) => (Outcome::Failure, why.clone()),
            TaskStatus::Running => (Outcome::Failure, "still running when the run ended".into()),
        };
        RobotReport {
            outcome,
            reason,
            metrics: m,
        }
    }

    fn trace_columns(&self) -> &'static [&'static str] {
        &TRACE_COLUMNS
    }

    fn trace_values(&self, state: &RoverState, world: &SimWorld, out: &mut Vec<f64>) {
        let pose = world
            .body_pose(state.body.chassis)
            .unwrap_or_else(Isometry3::identity);
        let gt = state.body.pose2(world);
        let o = state.odometry.pose;
        out.extend([
            gt.x,
            gt.y,
            pose.translation.z,
            gt.yaw,
            state.held_velocity.linear_mps,
            state.held_velocity.angular_radps,
            state.ramp.current.left_radps,
            state.ramp.current.right_radps,
            o.x,
            o.y,
            o.yaw,
        ]);
    }

    fn body_pose(&self, state: &RoverState, world: &SimWorld) -> Option<Isometry3<f64>> {
        world.body_pose(state.body.chassis)
    }

    fn planned_path<'s>(&self, state: &'s RoverState) -> Option<&'s [[f64; 2]]> {
        state.nav.as_ref().map(|n| n.path.points_m.as_slice())
    }

    fn plans_path(&self) -> bool {
        matches!(self.controller, Controller::Navigation(_))
    }

    fn command_json(&self, state: &RoverState) -> serde_json::Value {
        json!({
            "linear_mps": state.held_velocity.linear_mps,
            "angular_radps": state.held_velocity.angular_radps,
            "wheel_left_radps": state.ramp.current.left_radps,
            "wheel_right_radps": state.ramp.current.right_radps,
        })
    }

    fn metrics_json(&self, state: &RoverState) -> serde_json::Value {
        json!({
            "path_length_m": state.metrics.path_length_m,
            "collisions": state.metrics.collisions,
            "min_clearance_m": state.metrics.min_clearance_m,
            "camera_frames": state.metrics.camera_frames,
        })
    }

    fn observation(&self, state: &RoverState, world: &SimWorld) -> Observation {
        let c = state.body.chassis;
        let v = world.body_linvel(c).unwrap_or_default();
        let w = world.body_angvel(c).unwrap_or_default();
        Observation {
            pose: Observation::pose_of(&world.body_pose(c).unwrap_or_else(Isometry3::identity)),
            velocity: [v.x, v.y, v.z, w.x, w.y, w.z],
            joints: vec![state.encoders.left_rad, state.encoders.right_rad],
            wrench: [0.0; 6],
        }
    }

    fn time_limit_steps(&self) -> u64 {
        self.time_limit_steps
    }
}

impl RoverModel {
    /// The pose the navigation pipeline works on: the wheel odometry's with
    /// `localization: Odometry`, the visual odometry's with `VisualOdometry`, else the
    /// ground truth (`GoToGoal` always uses the truth).
    fn navigation_pose(&self, state: &RoverState) -> Pose2 {
        use crate::scenario::Localization;
        match &self.controller {
            Controller::Navigation(n) => match n.tuning.localization {
                Localization::GroundTruth => state.ground_truth,
                Localization::Odometry => state.odometry.pose,
                Localization::VisualOdometry => state
                    .visual
                    .as_ref()
                    .map_or(state.odometry.pose, |vo| vo.pose(&state.odometry.pose)),
            },
            _ => state.ground_truth,
        }
    }
}
