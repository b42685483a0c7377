//! The close-ups' rims checked against each other ([`consensus`]).

use nalgebra::{Point3, Vector3};
use roboloop_control::arm::HoleEstimate;

/// The refined hole positions, checked against each other: the registration's error is
/// one rigid motion of the part, so the refined rims must agree on a single in-plane
/// correction (rotation about the part's normal plus a shift) of the coarse estimates.
/// Each triple of refined holes proposes one (2-D Procrustes in the plane of the coarse
/// estimates); the one that the most rims agree with within `tolerance_m` (ties: the
/// smaller total miss) is refitted to them. Holes without a rim or outside that set get
/// the corrected coarse estimate (height: the kept holes' mean correction along the
/// normal); the others keep their rims. With fewer than three agreeing rims nothing
/// changes.
/// Returns the positions and how many were replaced.
///
/// Measured with the learned workpiece mask (51 scans): a coarse registration 10-16 mm
/// off put one hole beyond the close-up's search radius, and a mask hole next to a rim
/// drew the circle fit 8 mm away, in 5 of 255 holes; the consensus fixed 4 of them and
/// moved one good rim (in a scan whose two astray rims happened to agree with two good
/// ones on a wrong correction). With labels it replaced none.
pub fn consensus(
    coarse: &[HoleEstimate],
    refined: &[Option<Vector3<f64>>],
    tolerance_m: f64,
) -> (Vec<Vector3<f64>>, usize) {
    let unchanged = || -> (Vec<Vector3<f64>>, usize) {
        let p = coarse
            .iter()
            .zip(refined)
            .map(|(c, r)| r.unwrap_or(c.position_m))
            .collect();
        (p, 0)
    };
    let Some(first) = coarse.first() else {
        return (Vec::new(), 0);
    };
    // The plane frame: the first coarse hole's (all share the registration's normal).
    let plane_from_base = first.frame().inverse();
    let local = |p: &Vector3<f64>| plane_from_base * Point3::from(*p);
    let mut inliers: Vec<usize> = (0..coarse.len().min(refined.len()))
        .filter(|&i| refined[i].is_some())
        .collect();
    let fit = |idx: &[usize]| {
        let n = idx.len() as f64;
        let (mut ca, mut cb) = (nalgebra::Vector2::zeros(), nalgebra::Vector2::zeros());
        let mut dz = 0.0;
        for &i in idx {
            let (a, b) = (
                local(&coarse[i].position_m),
                local(&refined[i].unwrap_or_default()),
            );
            ca += a.coords.xy() / n;
            cb += b.coords.xy() / n;
            dz += (b.z - a.z) / n;
        }
        let (mut dot, mut cross) = (0.0, 0.0);
        for &i in idx {
            let a = local(&coarse[i].position_m).coords.xy() - ca;
            let b = local(&refined[i].unwrap_or_default()).coords.xy() - cb;
            dot += a.dot(&b);
            cross += a.x * b.y - a.y * b.x;
        }
        let rot = nalgebra::Rotation2::new(cross.atan2(dot));
        let shift = cb - rot * ca;
        move |p: Point3<f64>| -> Point3<f64> {
            let xy = rot * p.coords.xy() + shift;
            Point3::new(xy.x, xy.y, p.z + dz)
        }
    };
    // The largest set of rims one correction explains: every triple proposes one (a
    // least-squares fit to two bad rims out of five still pulls away from the good ones).
    let residual = |f: &dyn Fn(Point3<f64>) -> Point3<f64>, i: usize| {
        let predicted = f(local(&coarse[i].position_m));
        (predicted - local(&refined[i].unwrap_or_default()))
            .xy()
            .norm()
    };
    let mut best: Option<(Vec<usize>, f64)> = None;
    let n = inliers.len();
    for a in 0..n {
        for b in a + 1..n {
            for c in b + 1..n {
                let f = fit(&[inliers[a], inliers[b], inliers[c]]);
                let agree: Vec<usize> = inliers
                    .iter()
                    .copied()
                    .filter(|&i| residual(&f, i) <= tolerance_m)
                    .collect();
                let spread: f64 = agree.iter().map(|&i| residual(&f, i)).sum();
                let better = match &best {
                    None => agree.len() >= 3,
                    Some((set, s)) => {
                        agree.len() > set.len() || (agree.len() == set.len() && spread < *s)
                    }
                };
                if better {
                    best = Some((agree, spread));
                }
            }
        }
    }
    let Some((set, _)) = best else {
        return unchanged();
    };
    inliers = set;
    let f = fit(&inliers);
    let base_from_plane = plane_from_base.inverse();
    let mut replaced = 0;
    let positions = coarse
        .iter()
        .enumerate()
        .map(|(i, c)| match refined.get(i).copied().flatten() {
            Some(r) if inliers.contains(&i) => r,
            _ => {
                replaced += 1;
                (base_from_plane * f(local(&c.position_m))).coords
            }
        })
        .collect();
    (positions, replaced)
}
