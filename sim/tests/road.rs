//! The road world builder: shape of the parametric road, metrics, seeds, and a surface
//! without gaps at the bends.

use nalgebra::Vector2;
use roboloop_sim::{
    Centreline, PhysicsSettings, RoadSpec, RoadWorld, SemanticClass, SimWorld, TextureKind,
};

fn default_road() -> RoadWorld {
    RoadWorld::build(&RoadSpec::default()).expect("default road")
}

#[test]
fn parametric_road_has_the_requested_length_and_gentle_curves() {
    let spec = RoadSpec::default();
    let road = default_road();
    let c = &road.centreline;
    assert!(
        (c.length_m() - spec.length_m).abs() < 1e-6,
        "{}",
        c.length_m()
    );
    // Starts at the origin heading +X, straight for the lead-in.
    assert!(c.point_at(0.0).norm() < 1e-12);
    let lead = c.point_at(spec.lead_in_m);
    assert!((lead.x - spec.lead_in_m).abs() < 1e-6 && lead.y.abs() < 1e-6);
    // Curvature from three consecutive samples never exceeds 1 / min_radius.
    let pts = c.points();
    let mut max_k = 0.0f64;
    let mut total_turn = 0.0f64;
    for w in pts.windows(3) {
        let (a, b) = (w[1] - w[0], w[2] - w[1]);
        let turn = (a.x * b.y - a.y * b.x).atan2(a.dot(&b));
        max_k = max_k.max(turn.abs() / (0.5 * (a.norm() + b.norm())));
        total_turn += turn.abs();
    }
    assert!(max_k <= 1.0 / spec.min_radius_m + 1e-3, "curvature {max_k}");
    assert!(
        total_turn.to_degrees() > 40.0,
        "total turn {}",
        total_turn.to_degrees()
    );
}

#[test]
fn seeds_change_the_road_and_repeat_exactly() {
    let a = RoadWorld::build(&RoadSpec::default()).expect("a");
    let b = RoadWorld::build(&RoadSpec::default()).expect("b");
    let c = RoadWorld::build(&RoadSpec {
        seed: 7,
        ..RoadSpec::default()
    })
    .expect("c");
    assert_eq!(a.centreline, b.centreline);
    let end = |r: &RoadWorld| r.centreline.point_at(r.centreline.length_m());
    assert!((end(&a) - end(&c)).norm() > 1.0);
}

#[test]
fn cross_track_and_progress_on_a_curve() {
    // A quarter circle of radius 20 m, centre (0, 20), from (0, 0) heading +X.
    let r = 20.0;
    let points: Vec<Vector2<f64>> = (0..=200)
        .map(|i| {
            let a = std::f64::consts::FRAC_PI_2 * i as f64 / 200.0;
            Vector2::new(r * a.sin(), r - r * a.cos())
        })
        .collect();
    let c = Centreline::new(points).expect("arc");
    let quarter = std::f64::consts::FRAC_PI_2 * r;
    assert!((c.length_m() - quarter).abs() < 1e-3);
    // A point 1.5 m outside the arc at 45 degrees: right of travel (the arc turns left).
    let a = std::f64::consts::FRAC_PI_4;
    let p = Vector2::new((r + 1.5) * a.sin(), r - (r + 1.5) * a.cos());
    let proj = c.project(p);
    assert!((proj.lateral_m + 1.5).abs() < 1e-2, "{proj:?}");
    assert!((c.cross_track_m(p) - 1.5).abs() < 1e-2);
    assert!((c.progress_m(p) - 0.5 * quarter).abs() < 2e-2);
    assert!((proj.heading_rad - a).abs() < 0.01);
    let near = c.project_near(p, 0.5 * quarter, 5.0);
    assert!((near.arc_length_m - proj.arc_length_m).abs() < 1e-9);
}

#[test]
fn objects_have_the_right_classes_and_textures() {
    let road = default_road();
    let ground = &road.objects[0];
    assert_eq!(ground.class, SemanticClass::Terrain);
    assert_eq!(ground.appearance.texture, TextureKind::Grass);
    let pieces: Vec<_> = road.objects[1..].iter().collect();
    assert!(pieces.len() > 30);
    for o in &pieces {
        assert_eq!(o.class, SemanticClass::Road);
        assert_eq!(o.appearance.texture, TextureKind::RoadMarkings);
        assert!(o.world_from_object.translation.z > 0.0);
    }
    // The whole thing goes into a world.
    let mut world = SimWorld::new(&PhysicsSettings::default());
    let handles = road.add_to(&mut world).expect("add");
    assert_eq!(handles.len(), road.objects.len());
    assert_eq!(world.tags()[0].class, SemanticClass::Terrain);
}

/// Sample the road densely: every point within half the width of the centre line is
/// covered by some road piece, and nothing clearly outside is. The pieces follow chords one
/// dash period long, so their outline may differ from the exact curve by the chord's
/// sagitta `L^2 / (8 R)`: that is the tolerance. A wedge gap at a joint would start on the
/// centre line itself, so it cannot hide in the tolerance.
#[test]
fn the_road_surface_has_no_gaps_at_bends() {
    for seed in [0, 1, 2, 3] {
        let spec = RoadSpec {
            seed,
            // Tighter than default curves to stress the joints.
            min_radius_m: 15.0,
            heading_change_deg: [60.0, 90.0],
            ..RoadSpec::default()
        };
        let road = RoadWorld::build(&spec).expect("road");
        let c = &road.centreline;
        let half = 0.5 * spec.width_m;
        let chord = 2.0 * spec.marking_offset_m;
        let sagitta = chord * chord / (8.0 * spec.min_radius_m) + 0.02;
        let mut s = 0.0;
        while s <= c.length_m() {
            let p = c.point_at(s);
            let h = c.heading_at(s);
            let normal = Vector2::new(-h.sin(), h.cos());
            for k in -20..=20 {
                let lateral = (half - sagitta) * k as f64 / 20.0;
                let q = p + normal * lateral;
                if c.project(q).distance_m > half - sagitta {
                    continue;
                }
                assert!(
                    road.surface_covers(q),
                    "seed {seed}: gap at s = {s:.2}, lateral {lateral:.2}"
                );
            }
            for side in [-1.0, 1.0] {
                let q = p + normal * side * (half + sagitta);
                if c.project(q).distance_m >= half + sagitta - 1e-9 {
                    assert!(
                        !road.surface_covers(q),
                        "seed {seed}: road spills at s = {s:.2}"
                    );
                }
            }
            s += 0.1;
        }
    }
}

#[test]
fn explicit_polyline_and_bad_specs() {
    let spec = RoadSpec {
        points_m: vec![[0.0, 0.0], [10.0, 0.0], [20.0, 5.0]],
        ..RoadSpec::default()
    };
    let road = RoadWorld::build(&spec).expect("polyline road");
    assert!((road.centreline.length_m() - (10.0 + 125f64.sqrt())).abs() < 1e-9);
    assert!(road.on_road(Vector2::new(10.0, 2.0)));
    assert!(!road.on_road(Vector2::new(10.0, -3.0)));
    for bad in [
        RoadSpec {
            width_m: 0.0,
            ..RoadSpec::default()
        },
        RoadSpec {
            points_m: vec![[1.0, 1.0]],
            ..RoadSpec::default()
        },
        RoadSpec {
            length_m: f64::NAN,
            ..RoadSpec::default()
        },
    ] {
        assert!(RoadWorld::build(&bad).is_err());
    }
}
