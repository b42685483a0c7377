//! Rendering is repeatable: the same scene and camera give identical colour, class, instance
//! and depth bytes twice on one renderer (also after another resolution was rendered in
//! between), on a second renderer, and on renderers used in parallel threads. A golden
//! digest pins the exact output of the sample scene on GL/llvmpipe.
//!
//! Re-bless the golden (after an intended change to the shader, the sample scene or the
//! llvmpipe version): `ROBOLOOP_BLESS=1 cargo test -p roboloop-render --test determinism --
//! --nocapture`, then paste the printed digest into `GOLDEN`. The golden is only compared
//! when the adapter is the one named in `GOLDEN_ADAPTER` (other drivers may round
//! differently); every other check runs on any adapter.

use roboloop_render::{BackendChoice, BenchScene, Frame, Renderer};

/// FNV-1a 64 digest of the sample scene at t = 0.5 s, 160x120, GL backend.
const GOLDEN: u64 = 0x2813_e31c_2c4b_fee9;
/// The adapter the golden was taken on.
const GOLDEN_ADAPTER: &str = "llvmpipe (LLVM 15.0.6, 256 bits)";

fn digest(frame: &Frame) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |b: u8| {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    };
    frame.color_rgba.iter().for_each(|&b| eat(b));
    frame.class_id.iter().for_each(|&b| eat(b));
    frame
        .instance_id
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .for_each(&mut eat);
    frame
        .depth_m
        .iter()
        .flat_map(|d| d.to_bits().to_le_bytes())
        .for_each(&mut eat);
    h
}

fn render_sample(r: &mut Renderer, scene: &BenchScene, w: u32, h: u32, frame: &mut Frame) {
    let camera = scene.camera(w, h).expect("camera");
    r.render(&scene.scene(0.5), &camera, frame).expect("render");
}

fn fresh() -> (Renderer, BenchScene) {
    let mut r = Renderer::new(BackendChoice::Gl).expect("GL adapter (Mesa llvmpipe) available");
    let scene = BenchScene::upload(&mut r).expect("upload");
    (r, scene)
}

#[test]
fn same_frame_twice_gives_identical_bytes() {
    let (mut r, scene) = fresh();
    let (mut a, mut b, mut other) = (Frame::new(), Frame::new(), Frame::new());
    render_sample(&mut r, &scene, 160, 120, &mut a);
    render_sample(&mut r, &scene, 320, 240, &mut other);
    render_sample(&mut r, &scene, 160, 120, &mut b);
    assert_eq!(a.color_rgba, b.color_rgba);
    assert_eq!(a.class_id, b.class_id);
    assert_eq!(a.instance_id, b.instance_id);
    let bits = |f: &Frame| f.depth_m.iter().map(|d| d.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a), bits(&b));
    // The frame is not trivially constant: several classes and finite depths are present.
    let classes: std::collections::BTreeSet<u8> = a.class_id.iter().copied().collect();
    assert!(classes.len() >= 5, "classes seen: {classes:?}");
    assert!(a.depth_m.iter().any(|d| d.is_finite()));

    let summary = r.adapter_info();
    let d = digest(&a);
    if std::env::var_os("ROBOLOOP_BLESS").is_some() {
        println!("GOLDEN = {d:#018x} on {}", summary.name);
    } else if summary.name == GOLDEN_ADAPTER {
        assert_eq!(
            d, GOLDEN,
            "sample scene digest changed on {summary}; re-bless if intended"
        );
    } else {
        eprintln!("golden digest skipped: adapter {summary} is not {GOLDEN_ADAPTER}");
    }
}

#[test]
fn renderers_in_parallel_threads_agree() {
    let reference = {
        let (mut r, scene) = fresh();
        let mut f = Frame::new();
        render_sample(&mut r, &scene, 128, 96, &mut f);
        digest(&f)
    };
    let threads: Vec<_> = (0..2)
        .map(|_| {
            std::thread::spawn(|| {
                let (mut r, scene) = fresh();
                let mut f = Frame::new();
                (0..5)
                    .map(|_| {
                        render_sample(&mut r, &scene, 128, 96, &mut f);
                        digest(&f)
                    })
                    .collect::<Vec<u64>>()
            })
        })
        .collect();
    for t in threads {
        let digests = t.join().expect("render thread");
        assert!(
            digests.iter().all(|&d| d == reference),
            "{digests:x?} vs {reference:x}"
        );
    }
}

/// Each light count has its own pipeline (`LIGHT_COUNT` in the shader). Switching the
/// count frame to frame must pick the matching one: two lights, then one, none, and two
/// again give the first frame back; fewer lights only ever darken a pixel.
#[test]
fn light_count_changes_pick_the_matching_pipeline() {
    let (mut r, sample) = fresh();
    let camera = sample.camera(160, 120).expect("camera");
    let mut render = |lights: usize| {
        let mut scene = sample.scene(0.5);
        assert!(
            scene.lighting.directional.len() >= 2,
            "sample scene has two lights"
        );
        scene.lighting.directional.truncate(lights);
        let mut f = Frame::new();
        r.render(&scene, &camera, &mut f).expect("render");
        f
    };
    let two = render(2);
    let one = render(1);
    let none = render(0);
    let again = render(2);
    assert_eq!(digest(&two), digest(&again));
    assert_ne!(digest(&two), digest(&one));
    assert_ne!(digest(&one), digest(&none));
    // Labels and depth do not depend on the lighting.
    assert_eq!(two.class_id, none.class_id);
    assert_eq!(two.instance_id, one.instance_id);
    let rgb_sum = |f: &Frame| -> u64 {
        f.color_rgba
            .chunks_exact(4)
            .map(|p| u64::from(p[0]) + u64::from(p[1]) + u64::from(p[2]))
            .sum()
    };
    let brighter_or_equal = |a: &Frame, b: &Frame| {
        a.color_rgba
            .chunks_exact(4)
            .zip(b.color_rgba.chunks_exact(4))
            .all(|(p, q)| (0..3).all(|c| p[c] >= q[c]))
    };
    assert!(brighter_or_equal(&two, &one) && brighter_or_equal(&one, &none));
    assert!(rgb_sum(&two) > rgb_sum(&one) && rgb_sum(&one) > rgb_sum(&none));
}

/// Frustum culling changes no pixel: from the middle of the sample room, turned to eight
/// headings (so boxes fall behind, beside and across the image edges), frames with and
/// without culling are the same bytes, and culling did skip instances.
#[test]
fn frustum_culling_changes_no_pixel() {
    let (mut r, sample) = fresh();
    let scene = sample.scene(0.5);
    let mut camera = sample.camera(160, 120).expect("camera");
    let (mut on, mut off) = (Frame::new(), Frame::new());
    let mut skipped = 0;
    for k in 0..8 {
        let heading = f64::from(k) * std::f64::consts::FRAC_PI_4;
        let eye = nalgebra::Point3::new(0.3, -0.2, 1.2);
        let target = eye + nalgebra::Vector3::new(heading.cos(), heading.sin(), -0.35);
        camera.world_from_camera =
            roboloop_render::look_at(&eye, &target, &nalgebra::Vector3::z()).expect("pose");
        r.set_frustum_culling(true);
        r.render(&scene, &camera, &mut on).expect("render");
        let drawn = r.drawn_instances();
        r.set_frustum_culling(false);
        r.render(&scene, &camera, &mut off).expect("render");
        assert_eq!(r.drawn_instances(), scene.instances.len());
        skipped += scene.instances.len() - drawn;
        assert_eq!(
            digest(&on),
            digest(&off),
            "heading {k}: culling changed the frame"
        );
        let ids: std::collections::BTreeSet<u16> = on.instance_id.iter().copied().collect();
        assert!(ids.len() > 3, "heading {k} sees only {ids:?}");
    }
    assert!(
        skipped > 8 * 5,
        "culling skipped only {skipped} instances in 8 views"
    );
}

#[test]
fn a_scene_outgrowing_the_instance_buffer_renders_the_same_pixels() {
    let (mut r, sample) = fresh();
    let scene = sample.scene(0.5);
    let first = sample.camera(160, 120).expect("camera");
    let mut second = first.clone();
    let eye = nalgebra::Point3::new(0.3, -0.2, 1.2);
    let target = eye + nalgebra::Vector3::new(0.8, 0.3, -0.35);
    second.world_from_camera =
        roboloop_render::look_at(&eye, &target, &nalgebra::Vector3::z()).expect("pose");
    let mut want = Frame::new();
    {
        let (mut other, _) = fresh();
        other.set_frustum_culling(false);
        other.render(&scene, &second, &mut want).expect("render");
    }
    r.set_frustum_culling(false);
    let mut frame = Frame::new();
    r.render(&scene, &first, &mut frame).expect("render");
    assert_ne!(digest(&frame), digest(&want), "the two views differ");
    // 150 more instances, drawn (culling is off) but 50 m behind the second camera: the
    // frame data buffer outgrows its 64 instances (a new buffer and globals bind group),
    // and the frame is that of the scene alone, seen from the second camera (a stale bind
    // group would still show the first camera's view).
    let behind = second.world_from_camera * nalgebra::Point3::new(0.0, 0.0, -50.0);
    let mut crowded = scene.clone();
    for k in 0..150 {
        let mut extra = scene.instances[k % scene.instances.len()].clone();
        extra.world_from_mesh.translation.vector = behind.coords.cast::<f32>();
        crowded.instances.push(extra);
    }
    r.render(&crowded, &second, &mut frame).expect("render");
    assert_eq!(r.drawn_instances(), crowded.instances.len());
    assert_eq!(digest(&frame), digest(&want));
    // And the grown buffer still serves the small scene.
    r.render(&scene, &second, &mut frame).expect("render");
    assert_eq!(digest(&frame), digest(&want));
}
