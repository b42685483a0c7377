//! End to end without a renderer: the quadrotor with the PX4-like stack follows a curved
//! road on camera input alone, where the camera's road mask is synthesised analytically.
//!
//! Loop: physics and rate loop at 400 Hz; every 25 ms (the paper's MAVROS interval) a
//! 128x128 nadir mask is rasterised from the road geometry, RENA finds the target pixel,
//! `ground_from_nadir_pixel` puts it on the ground, `RenaGuidance` turns it into a velocity
//! and yaw-rate setpoint, and the offboard interface streams it to the stack.
//!
//! Camera model: nadir and gimbal-stabilised (roll and pitch do not move the image), at the
//! vehicle's position and heading, image top = body forward, horizontal field of view 90
//! degrees, height = the vehicle's altitude above the ground plane z = 0. This is the model
//! `ground_from_nadir_pixel` inverts, so the mask and its back-projection agree exactly
//! (up to pixels).

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector2, Vector3};
use roboloop_control::Pose2;
use roboloop_control::px4::{
    FlightMode, FlightStack, Px4Params, RenaGuidance, RenaGuidanceParams, TrajectorySetpoint,
    ground_from_nadir_pixel,
};
use roboloop_perception::{Mask, Rena, RenaParams, RenaResult};
use roboloop_sim::{
    Centreline, PhysicsSettings, Quadrotor, QuadrotorParams, RoadSpec, RoadWorld, SimWorld,
};

const DT: f64 = 1.0 / 400.0;
const GRAVITY: f64 = 9.81;
const IMAGE: u32 = 128;
const HFOV: f64 = std::f64::consts::FRAC_PI_2;
const ALTITUDE: f64 = 8.0;
const GUIDANCE_DT: f64 = 0.025;

/// The road seen by a nadir camera at `pose` and `height_m`: pixels whose centre lies on
/// the road polygon (the quads between consecutive centre-line samples offset by half the
/// width), rasterised with an inclusive edge test so neighbouring quads leave no cracks.
struct MaskSynth {
    points: Vec<Vector2<f64>>,
    normals: Vec<Vector2<f64>>,
    arc: Vec<f64>,
    half_width: f64,
}

impl MaskSynth {
    fn new(c: &Centreline, width_m: f64) -> Self {
        let points = c.points().to_vec();
        let n = points.len();
        let normals = (0..n)
            .map(|i| {
                let d = points[(i + 1).min(n - 1)] - points[i.saturating_sub(1)];
                Vector2::new(-d.y, d.x).normalize()
            })
            .collect();
        let mut arc = vec![0.0];
        for w in points.windows(2) {
            arc.push(arc[arc.len() - 1] + (w[1] - w[0]).norm());
        }
        Self {
            points,
            normals,
            arc,
            half_width: 0.5 * width_m,
        }
    }

    fn render(&self, pose: &Pose2, height_m: f64, near_s: f64, mask: &mut Mask) {
        mask.resize(IMAGE, IMAGE);
        mask.data.fill(0);
        let size = IMAGE as f64;
        let m_per_px = 2.0 * height_m * (HFOV / 2.0).tan() / size;
        let (s, c) = pose.yaw.sin_cos();
        let to_pixel = |g: Vector2<f64>| {
            let d = g - Vector2::new(pose.x, pose.y);
            let forward = c * d.x + s * d.y;
            let left = -s * d.x + c * d.y;
            Vector2::new(
                size / 2.0 - left / m_per_px,
                size / 2.0 - forward / m_per_px,
            )
        };
        let reach = size * m_per_px + self.half_width;
        for i in 0..self.points.len() - 1 {
            if (self.arc[i] - near_s).abs() > reach {
                continue;
            }
            let (a, b) = (self.points[i], self.points[i + 1]);
            let (na, nb) = (self.normals[i], self.normals[i + 1]);
            let h = self.half_width;
            let quad = [
                to_pixel(a + na * h),
                to_pixel(b + nb * h),
                to_pixel(b - nb * h),
                to_pixel(a - na * h),
            ];
            fill_convex(mask, &quad);
        }
    }
}

fn fill_convex(mask: &mut Mask, quad: &[Vector2<f64>; 4]) {
    let (w, h) = (mask.width as f64, mask.height as f64);
    let lo = quad
        .iter()
        .fold(Vector2::repeat(f64::INFINITY), |m, p| m.inf(p));
    let hi = quad
        .iter()
        .fold(Vector2::repeat(f64::NEG_INFINITY), |m, p| m.sup(p));
    if hi.x < 0.0 || hi.y < 0.0 || lo.x > w || lo.y > h {
        return;
    }
    let area2: f64 = (0..4)
        .map(|k| {
            let (p, q) = (quad[k], quad[(k + 1) % 4]);
            p.x * q.y - p.y * q.x
        })
        .sum();
    let sign = if area2 >= 0.0 { 1.0 } else { -1.0 };
    let x0 = (lo.x - 0.5).floor().max(0.0) as u32;
    let x1 = ((hi.x - 0.5).ceil().min(w - 1.0)).max(0.0) as u32;
    let y0 = (lo.y - 0.5).floor().max(0.0) as u32;
    let y1 = ((hi.y - 0.5).ceil().min(h - 1.0)).max(0.0) as u32;
    for y in y0..=y1 {
        for x in x0..=x1 {
            let p = Vector2::new(x as f64 + 0.5, y as f64 + 0.5);
            let inside = (0..4).all(|k| {
                let (a, b) = (quad[k], quad[(k + 1) % 4]);
                let e = b - a;
                let r = p - a;
                sign * (e.x * r.y - e.y * r.x) >= -1e-9
            });
            if inside {
                mask.set(x, y, true);
            }
        }
    }
}

/// What one flight measured (printed by the test).
#[derive(Debug)]
#[allow(dead_code)]
struct FlightReport {
    flown_along_m: f64,
    secs: f64,
    mean_speed_mps: f64,
    xte_mean_m: f64,
    xte_rms_m: f64,
    xte_max_m: f64,
    altitude_rms_m: f64,
    no_road_frames: usize,
    frames: usize,
}

fn fly_road(spec: &RoadSpec, start_s: f64, distance_m: f64) -> FlightReport {
    let road = RoadWorld::build(spec).expect("road");
    let centre = &road.centreline;
    let mut world = SimWorld::new(&PhysicsSettings {
        dt_secs: DT,
        gravity_mps2: [0.0, 0.0, -GRAVITY],
        ..PhysicsSettings::default()
    });
    road.add_to(&mut world).expect("road objects");
    let params = QuadrotorParams::default();
    let start = centre.point_at(start_s);
    let yaw = centre.heading_at(start_s);
    let pose = Isometry3::from_parts(
        Translation3::new(
            start.x,
            start.y,
            road.surface_height_m + params.resting_height_m(),
        ),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
    );
    let mut quad = Quadrotor::spawn(&mut world, &params, "uav", 0, pose);
    let px4 = Px4Params {
        mpc_thr_hover: params.hover_command(GRAVITY),
        ..Px4Params::default()
    };
    let mut stack = FlightStack::new(px4, params.mixer().expect("mixer"));
    let mut t = 0.0;
    let step =
        |world: &mut SimWorld, quad: &mut Quadrotor, stack: &mut FlightStack, t: &mut f64| {
            let state = quad.state(world);
            let out = stack.step(*t, DT, &state);
            quad.apply(world, out.commands, DT);
            world.step();
            *t += DT;
        };
    // Take off and hold.
    let s0 = quad.state(&world);
    stack.commander_mut().arm().expect("arm");
    stack
        .commander_mut()
        .takeoff(ALTITUDE, &s0)
        .expect("takeoff");
    while !matches!(stack.mode(), FlightMode::Hold { .. }) {
        step(&mut world, &mut quad, &mut stack, &mut t);
        assert!(t < 20.0, "no hold: {:?}", stack.mode());
    }
    // Follow the road on the synthesised camera.
    let synth = MaskSynth::new(centre, road.width_m);
    let mut rena = Rena::new(RenaParams::default());
    let guidance_params = RenaGuidanceParams {
        max_speed_mps: 2.5,
        ..RenaGuidanceParams::default()
    };
    let mut guidance = RenaGuidance::new();
    let mut mask = Mask::new(IMAGE, IMAGE);
    let mut progress = centre.progress_m(Vector2::new(start.x, start.y));
    let begin = progress;
    let t_begin = t;
    let (mut n, mut sum, mut sum_sq, mut max) = (0usize, 0.0, 0.0, 0.0f64);
    let mut alt_sq = 0.0;
    let (mut frames, mut no_road) = (0usize, 0usize);
    let mut next_frame = t;
    let mut offboard = false;
    while progress - begin < distance_m {
        if t >= next_frame - 1e-9 {
            next_frame += GUIDANCE_DT;
            let s = quad.state(&world);
            let pose2 = Pose2::new(s.position_m.x, s.position_m.y, s.yaw_rad());
            let height = s.position_m.z;
            synth.render(&pose2, height, progress, &mut mask);
            frames += 1;
            let setpoint = match rena.extract(&mask) {
                RenaResult::Road(r) => {
                    let target = ground_from_nadir_pixel(
                        r.target_px,
                        Vector2::new(IMAGE as f64, IMAGE as f64),
                        HFOV,
                        height,
                        &pose2,
                    );
                    guidance
                        .update(&guidance_params, target, &pose2, GUIDANCE_DT)
                        .to_setpoint(ALTITUDE)
                }
                RenaResult::NoRoad(_) => {
                    no_road += 1;
                    TrajectorySetpoint {
                        position_m: Some(Vector3::new(f64::NAN, f64::NAN, ALTITUDE)),
                        velocity_mps: Some(Vector3::zeros()),
                        yaw_rate_radps: Some(0.0),
                        ..Default::default()
                    }
                }
            };
            stack.submit_setpoint(t, setpoint);
            if !offboard {
                stack.start_offboard(t).expect("offboard");
                offboard = true;
            }
        }
        step(&mut world, &mut quad, &mut stack, &mut t);
        let s = quad.state(&world);
        let p = Vector2::new(s.position_m.x, s.position_m.y);
        let proj = centre.project_near(p, progress, 10.0);
        progress = proj.arc_length_m;
        if t - t_begin > 1.0 {
            n += 1;
            sum += proj.distance_m;
            sum_sq += proj.distance_m * proj.distance_m;
            max = max.max(proj.distance_m);
            alt_sq += (s.position_m.z - ALTITUDE).powi(2);
        }
        assert!(world.check_finite().is_ok());
        assert!(
            t - t_begin < 60.0,
            "too slow: {:.1} m in 60 s",
            progress - begin
        );
    }
    let secs = t - t_begin;
    let n = n.max(1) as f64;
    FlightReport {
        flown_along_m: progress - begin,
        secs,
        mean_speed_mps: (progress - begin) / secs,
        xte_mean_m: sum / n,
        xte_rms_m: (sum_sq / n).sqrt(),
        xte_max_m: max,
        altitude_rms_m: (alt_sq / n).sqrt(),
        no_road_frames: no_road,
        frames,
    }
}

/// Total absolute heading change of the centre line between two arc lengths, degrees.
fn turning_deg(c: &Centreline, from_m: f64, to_m: f64) -> f64 {
    let mut total = 0.0;
    let mut s = from_m;
    while s + 0.5 <= to_m {
        let d = c.heading_at(s + 0.5) - c.heading_at(s);
        total += d.sin().atan2(d.cos()).abs();
        s += 0.5;
    }
    total.to_degrees()
}

#[test]
fn follows_a_curved_road_on_synthesised_camera_masks() {
    let spec = RoadSpec::default();
    let road = RoadWorld::build(&spec).expect("road");
    let (start, distance) = (5.0, 130.0);
    let turn = turning_deg(&road.centreline, start, start + distance);
    let report = fly_road(&spec, start, distance);
    println!("seed 0, {turn:.0} deg of turns flown: {report:#?}");
    assert!(turn > 60.0, "the flown part must be curved: {turn} deg");
    assert!(report.flown_along_m >= distance);
    assert!(
        report.xte_max_m < 1.0,
        "max cross-track {} m",
        report.xte_max_m
    );
    assert!(
        report.mean_speed_mps > 2.2,
        "speed {}",
        report.mean_speed_mps
    );
    assert_eq!(report.no_road_frames, 0);
}

#[test]
fn follows_tighter_roads_of_several_seeds() {
    for seed in 1..=4 {
        let spec = RoadSpec {
            seed,
            length_m: 100.0,
            lead_in_m: 10.0,
            min_radius_m: 25.0,
            heading_change_deg: [40.0, 70.0],
            ..RoadSpec::default()
        };
        let report = fly_road(&spec, 5.0, 85.0);
        let road = RoadWorld::build(&spec).expect("road");
        let turn = turning_deg(&road.centreline, 5.0, 90.0);
        println!(
            "seed {seed}: {turn:.0} deg of turns, speed {:.2} m/s, cross-track mean {:.3} / rms {:.3} / max {:.3} m",
            report.mean_speed_mps, report.xte_mean_m, report.xte_rms_m, report.xte_max_m
        );
        assert!(
            report.xte_max_m < 1.0,
            "seed {seed}: max cross-track {} m",
            report.xte_max_m
        );
        assert!(
            report.mean_speed_mps > 2.0,
            "seed {seed}: speed {}",
            report.mean_speed_mps
        );
    }
}
