//! Tests of the parent module.

use super::*;

/// A road whose centre is `centre(y)` and whose width is `width` px.
fn road(w: u32, h: u32, width: f64, centre: impl Fn(f64) -> f64) -> Mask {
    Mask::from_fn(w, h, |x, y| {
        let c = centre(y as f64 + 0.5);
        ((x as f64 + 0.5) - c).abs() <= 0.5 * width
    })
}

fn estimate(mask: &Mask) -> RoadEstimate {
    match rena(mask, &RenaParams::default()) {
        RenaResult::Road(r) => *r,
        RenaResult::NoRoad(why) => panic!("no road: {why:?}"),
    }
}

#[test]
fn straight_road_gives_a_centred_target_and_no_heading() {
    let m = road(224, 224, 60.0, |_| 112.0);
    let r = estimate(&m);
    assert_eq!(r.source, CentreSource::Both);
    assert!((r.target_px.x - 112.0).abs() < 1.0, "{:?}", r.target_px);
    assert!((r.target_px.y - 56.0).abs() < 1e-9);
    assert!(r.heading_rad.abs() < 0.02, "{}", r.heading_rad);
    assert!((r.width_px - 60.0).abs() < 2.0, "{}", r.width_px);
    assert!(r.target_on_road);
    let (l, rt) = (
        r.left.as_ref().expect("left"),
        r.right.as_ref().expect("right"),
    );
    assert!((l.x_at(100.0) - 82.0).abs() < 1.0 && (rt.x_at(100.0) - 142.0).abs() < 1.0);
}

#[test]
fn slanted_road_gives_its_heading() {
    // Centre moves 0.3 px left per row upwards: heading atan(0.3) to the left.
    let m = road(224, 224, 50.0, |y| 112.0 - 0.3 * (224.0 - y));
    let r = estimate(&m);
    assert!(
        (r.heading_rad - 0.3f64.atan()).abs() < 0.03,
        "{}",
        r.heading_rad
    );
    let expected_x = 112.0 - 0.3 * (224.0 - 56.0);
    assert!(
        (r.target_px.x - expected_x).abs() < 1.5,
        "{:?}",
        r.target_px
    );
}

#[test]
fn curved_road_bends_the_target() {
    // A right-hand curve of radius 300 px, centre passing the bottom-middle.
    let radius = 300.0;
    let centre = |y: f64| {
        let up = 224.0 - y;
        112.0 + radius - (radius * radius - up * up).sqrt()
    };
    let m = road(224, 224, 50.0, centre);
    let r = estimate(&m);
    assert!(
        (r.target_px.x - centre(r.target_px.y)).abs() < 1.5,
        "{:?}",
        r.target_px
    );
    // Heading at the target: the road turns right (negative).
    let up = 224.0 - r.target_px.y;
    let expected = -(up / (radius * radius - up * up).sqrt()).atan();
    assert!(
        (r.heading_rad - expected).abs() < 0.05,
        "{} vs {expected}",
        r.heading_rad
    );
}

#[test]
fn road_offset_to_one_side_and_leaving_the_image() {
    // Only the left edge is visible: the road runs off the right border.
    let mut rena = Rena::new(RenaParams::default());
    let straight = road(224, 224, 60.0, |_| 112.0);
    estimate_with(&mut rena, &straight);
    let offset = road(224, 224, 200.0, |_| 200.0);
    let r = estimate_with(&mut rena, &offset);
    // The left edge is at 100; with the remembered width of 60 the centre is 130.
    assert_eq!(r.source, CentreSource::LeftOnly);
    assert!((r.target_px.x - 130.0).abs() < 1.5, "{:?}", r.target_px);
    // A narrow road offset to the right: both sides, target on it.
    let right = road(224, 224, 40.0, |_| 150.0);
    let r = estimate(&right);
    assert_eq!(r.source, CentreSource::Both);
    assert!((r.target_px.x - 150.0).abs() < 1.0 && r.centre_offset_px > 35.0);
}

fn estimate_with(rena: &mut Rena, m: &Mask) -> RoadEstimate {
    match rena.extract(m) {
        RenaResult::Road(r) => *r,
        RenaResult::NoRoad(why) => panic!("no road: {why:?}"),
    }
}

#[test]
fn road_turning_out_of_the_side_keeps_the_target_on_the_visible_part() {
    // Straight up to row 75, turning left there and leaving through the left border.
    let m = Mask::from_fn(224, 224, |x, y| {
        let up = y >= 100 && (87..137).contains(&x);
        let across = (75..125).contains(&y) && x < 137;
        up || across
    });
    let r = estimate(&m);
    assert!(r.target_px.y >= 74.0, "{:?}", r.target_px);
    assert!(r.target_on_road, "{:?}", r.target_px);
}

#[test]
fn noisy_mask_with_holes_and_specks() {
    let clean = road(224, 224, 60.0, |y| 112.0 - 0.2 * (224.0 - y));
    let mut m = clean.clone();
    // Deterministic salt-and-pepper noise (5 %) plus a big hole in the road.
    let mut state = 12345u64;
    for i in 0..m.data.len() {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        if (state >> 33) % 100 < 5 {
            m.data[i] ^= 1;
        }
    }
    for y in 150..175 {
        for x in 95..115 {
            m.set(x, y, false);
        }
    }
    let r = estimate(&m);
    let truth = estimate(&clean);
    assert!(
        (r.target_px - truth.target_px).norm() < 3.0,
        "{:?} vs {:?}",
        r.target_px,
        truth.target_px
    );
    assert!((r.heading_rad - truth.heading_rad).abs() < 0.05);
}

#[test]
fn empty_full_and_broken_masks_say_no_road() {
    let empty = Mask::new(224, 224);
    assert_eq!(
        rena(&empty, &RenaParams::default()),
        RenaResult::NoRoad(NoRoad::NoRoadAtBottom)
    );
    let mut full = Mask::new(64, 64);
    full.data.fill(1);
    assert!(matches!(
        rena(&full, &RenaParams::default()),
        RenaResult::NoRoad(_)
    ));
    let broken = Mask {
        width: 10,
        height: 10,
        data: vec![1; 3],
    };
    assert_eq!(
        rena(&broken, &RenaParams::default()),
        RenaResult::NoRoad(NoRoad::InvalidMask)
    );
    let tiny = Mask::new(1, 1);
    assert_eq!(
        rena(&tiny, &RenaParams::default()),
        RenaResult::NoRoad(NoRoad::InvalidMask)
    );
    // Road only in the top half: nothing at the bottom to start from.
    let top = Mask::from_fn(64, 64, |_, y| y < 20);
    assert!(matches!(
        rena(&top, &RenaParams::default()),
        RenaResult::NoRoad(_)
    ));
}

#[test]
fn fork_picks_one_branch() {
    // A 50 px road splitting at row 130 into branches diverging at +-0.6 px per row.
    let m = Mask::from_fn(224, 224, |x, y| {
        let (x, y) = (x as f64 + 0.5, y as f64 + 0.5);
        let up = (130.0 - y).max(0.0);
        (x - (112.0 - 0.6 * up)).abs() <= 25.0 || (x - (112.0 + 0.6 * up)).abs() <= 25.0
    });
    let r = estimate(&m);
    assert!(r.target_on_road, "{:?} from {:?}", r.target_px, r.source);
    assert!(r.source != CentreSource::Both);
}

#[test]
fn bfs_baseline_agrees_with_rena() {
    let m = road(224, 224, 60.0, |y| 112.0 + 0.002 * (224.0 - y).powi(2));
    let mut rena = Rena::new(RenaParams::default());
    let a = estimate_with(&mut rena, &m);
    let b = match rena.extract_bfs(&m) {
        RenaResult::Road(r) => *r,
        RenaResult::NoRoad(why) => panic!("no road: {why:?}"),
    };
    assert!(
        (a.target_px - b.target_px).norm() < 1.0,
        "{:?} vs {:?}",
        a.target_px,
        b.target_px
    );
    assert!((a.heading_rad - b.heading_rad).abs() < 0.02);
    // RENA touches the boundary only; BFS the whole road.
    assert!(a.boundary_pixels.len() <= b.boundary_pixels.len() + 10);
}

/// Time per call on a 224x224 curved road (the benchmark size). Ignored by
/// default: `cargo test -p roboloop-perception --release --lib rena_timing -- --ignored
/// --nocapture`.
#[test]
#[ignore = "timing, not a check"]
fn rena_timing_224() {
    let m = road(224, 224, 60.0, |y| 112.0 + 0.002 * (224.0 - y).powi(2));
    let mut rena = Rena::new(RenaParams::default());
    // Best of ten batches: the machine may be shared.
    let best = |rena: &mut Rena, bfs: bool, n: usize| {
        (0..10)
            .map(|_| {
                let start = std::time::Instant::now();
                for _ in 0..n {
                    let r = if bfs {
                        rena.extract_bfs(&m)
                    } else {
                        rena.extract(&m)
                    };
                    assert!(r.road().is_some());
                }
                start.elapsed().as_secs_f64() / n as f64
            })
            .fold(f64::INFINITY, f64::min)
    };
    let fast = best(&mut rena, false, 200);
    let bfs = best(&mut rena, true, 50);
    println!(
        "224x224, best of 10: RENA {:.1} us, eight-neighbourhood BFS {:.1} us per call",
        fast * 1e6,
        bfs * 1e6
    );
}

#[test]
fn road_off_centre_at_the_bottom_still_found() {
    // The bottom-middle pixel is grass; the road is left of it.
    let m = road(160, 120, 30.0, |_| 40.0);
    let r = estimate(&m);
    assert!((r.target_px.x - 40.0).abs() < 1.0, "{:?}", r.target_px);
}
