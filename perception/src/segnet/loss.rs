//! Balanced cross-entropy (irdc-net-mobile-robot.txt, Eq. 1).
//!
//! For each image, `beta = 1 - positives / (H W)`; a positive pixel's cross-entropy is
//! weighted by `beta`, a negative one's by `1 - beta`, so the rarer class counts more.
//! `p` is the softmax probability of class 1 from the two logits. The loss is the mean
//! over all pixels of the batch:
//! `L = -1/N sum [beta y log p + (1 - beta)(1 - y) log(1 - p)]`.
//!
//! [`weighted_balanced_cross_entropy`] scales the negative term by a further factor
//! `w_neg`: with `w_neg > 1` a negative pixel taken for positive (for the floor task, an
//! obstacle taken for free floor, the error a robot drives into) costs more than the
//! reverse. `w_neg = 1` is the seeds' loss, bit for bit.
//!
//! [`edge_aware_loss`] is EDRSNet's multi-task loss (edrsnet-uav-road-following.txt,
//! Eq. 2): `L = lambda1 loss1 + lambda2 loss2`, `lambda1 = 1`, `lambda2 = 9`, where loss1
//! is Dice + focal loss on the segmentation logits against the mask and loss2 the same on
//! the edge head's logits against the edge target [`edge_target`] derives from the mask.
//! [`LossKind`] says which of the two a training run minimises.

use super::error::{Result, SegnetError};
use super::models::Arch;
use super::tensor::Tensor;

/// Loss and gradient w.r.t. the logits `[n, 2, h, w]`, given labels `n * h * w` (0 or 1).
pub fn balanced_cross_entropy(logits: &Tensor, labels: &[u8]) -> (f32, Tensor) {
    weighted_balanced_cross_entropy(logits, labels, 1.0)
}

/// [`balanced_cross_entropy`] with the negative class's weight multiplied by
/// `negative_weight` (see the module docs).
pub fn weighted_balanced_cross_entropy(
    logits: &Tensor,
    labels: &[u8],
    negative_weight: f32,
) -> (f32, Tensor) {
    assert_eq!(logits.c, 2, "two-class logits");
    let plane = logits.plane();
    assert_eq!(labels.len(), logits.n * plane, "label count");
    let total = (logits.n * plane) as f64;
    let mut grad = logits.zeros_like();
    let mut loss = 0.0f64;
    for b in 0..logits.n {
        let lab = &labels[b * plane..(b + 1) * plane];
        let positives = lab.iter().filter(|&&y| y != 0).count();
        let beta = 1.0 - positives as f32 / plane as f32;
        let z = logits.item(b);
        let g = grad.item_mut(b);
        for i in 0..plane {
            let (z0, z1) = (z[i], z[plane + i]);
            // log-softmax, stable.
            let m = z0.max(z1);
            let lse = m + ((z0 - m).exp() + (z1 - m).exp()).ln();
            let (lp0, lp1) = (z0 - lse, z1 - lse);
            let p1 = lp1.exp();
            let (weight, y, lp) = if lab[i] != 0 {
                (beta, 1.0, lp1)
            } else {
                ((1.0 - beta) * negative_weight, 0.0, lp0)
            };
            loss -= f64::from(weight * lp);
            // d/dz1 of -w log p_y = w (p1 - y); d/dz0 = -that.
            let d = weight * (p1 - y) / total as f32;
            g[plane + i] = d;
            g[i] = -d;
        }
    }
    ((loss / total) as f32, grad)
}

/// Which loss the trainer minimises.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum LossKind {
    /// [`weighted_balanced_cross_entropy`] on the segmentation logits (every model but
    /// EDRSNet).
    BalancedCrossEntropy,
    /// [`edge_aware_loss`]: Dice + focal on the segmentation and, weighted 9, on the edge
    /// head (EDRSNet's; needs a model with an edge head).
    EdgeAware,
}

impl LossKind {
    /// Every loss, in declaration order.
    pub const ALL: [LossKind; 2] = [LossKind::BalancedCrossEntropy, LossKind::EdgeAware];

    /// The name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            LossKind::BalancedCrossEntropy => "balanced_ce",
            LossKind::EdgeAware => "edge_aware",
        }
    }

    /// Parses [`LossKind::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|l| l.name() == name)
    }

    /// The loss `arch` is trained with by default: its paper's.
    pub fn for_arch(arch: Arch) -> Self {
        match arch {
            Arch::Edrsnet => LossKind::EdgeAware,
            _ => LossKind::BalancedCrossEntropy,
        }
    }
}

/// Weight of the segmentation term of [`edge_aware_loss`] (lambda1 of Eq. 2).
pub const SEGMENTATION_WEIGHT: f32 = 1.0;
/// Weight of the edge term of [`edge_aware_loss`] (lambda2 of Eq. 2).
pub const EDGE_WEIGHT: f32 = 9.0;
/// The focal loss's focusing parameter gamma (the paper does not give it; 2 is Lin et
/// al.'s).
pub const FOCAL_GAMMA: f32 = 2.0;
/// The Dice loss's smoothing term (added to numerator and denominator).
pub const DICE_SMOOTH: f32 = 1.0;
/// [`edge_target`]'s radius in [`edge_aware_loss`]: the 3x3 support of the mask's
/// Laplacian (radius 1) dilated by a 3x3 square, as the paper dilates its Laplacian edges.
pub const EDGE_RADIUS: usize = 2;

/// The edge target of `n` masks of `width x height` (`labels`: `n * width * height`
/// values, nonzero = class 1): 1 where the `(2 radius + 1)^2` window around the pixel
/// (clipped to the image) holds both classes, else 0. Radius 1 is where the mask's
/// 8-neighbour Laplacian is nonzero; radius `r + 1` is radius `r` dilated by a 3x3 square
/// (so [`EDGE_RADIUS`] = 2 is the paper's dilated Laplacian edge label). Deterministic.
pub fn edge_target(labels: &[u8], width: usize, height: usize, radius: usize) -> Result<Vec<u8>> {
    let plane = width * height;
    if plane == 0 || !labels.len().is_multiple_of(plane) {
        return Err(SegnetError::Dataset(format!(
            "{} labels are not a whole number of {width}x{height} masks",
            labels.len()
        )));
    }
    let mut out = vec![0; labels.len()];
    // Whether the window is all class 1 / holds any class 1: across each row, then down
    // each column.
    let (mut all, mut any) = (vec![false; plane], vec![false; plane]);
    for (lab, edge) in labels.chunks(plane).zip(out.chunks_mut(plane)) {
        for y in 0..height {
            let row = &lab[y * width..(y + 1) * width];
            for x in 0..width {
                let win = &row[x.saturating_sub(radius)..(x + radius + 1).min(width)];
                all[y * width + x] = win.iter().all(|&v| v != 0);
                any[y * width + x] = win.iter().any(|&v| v != 0);
            }
        }
        for y in 0..height {
            let rows = y.saturating_sub(radius)..(y + radius + 1).min(height);
            for x in 0..width {
                let all = rows.clone().all(|r| all[r * width + x]);
                let any = rows.clone().any(|r| any[r * width + x]);
                edge[y * width + x] = u8::from(any && !all);
            }
        }
    }
    Ok(out)
}

fn check_two_class(logits: &Tensor, labels: &[u8], what: &str) -> Result<()> {
    if logits.c != 2 || labels.len() != logits.n * logits.plane() {
        return Err(SegnetError::Config(format!(
            "{what}: logits {:?} need 2 channels and {} labels, got {}",
            logits.shape(),
            logits.n * logits.plane(),
            labels.len()
        )));
    }
    Ok(())
}

/// Focal loss (Lin et al.) and its gradient w.r.t. the logits `[n, 2, h, w]`:
/// `-1/N sum (1 - p_t)^gamma log p_t`, `p_t` the softmax probability of the pixel's class;
/// gamma 0 is the plain cross-entropy.
pub fn focal_loss(logits: &Tensor, labels: &[u8], gamma: f32) -> Result<(f32, Tensor)> {
    check_two_class(logits, labels, "focal loss")?;
    let plane = logits.plane();
    let total = (logits.n * plane) as f32;
    let mut grad = logits.zeros_like();
    let mut loss = 0.0f64;
    for b in 0..logits.n {
        let lab = &labels[b * plane..(b + 1) * plane];
        let z = logits.item(b);
        let g = grad.item_mut(b);
        for i in 0..plane {
            let (z0, z1) = (z[i], z[plane + i]);
            let m = z0.max(z1);
            let lse = m + ((z0 - m).exp() + (z1 - m).exp()).ln();
            let (lp0, lp1) = (z0 - lse, z1 - lse);
            // log p_t, 1 - p_t, and the sign of d p_t / d (z1 - z0).
            let (lpt, q, s) = if lab[i] != 0 {
                (lp1, lp0.exp(), 1.0)
            } else {
                (lp0, lp1.exp(), -1.0)
            };
            let pt = lpt.exp();
            let qg = q.powf(gamma);
            loss -= f64::from(qg * lpt);
            // d/d(z1 - z0) of -(1 - p_t)^g log p_t = s (1 - p_t)^g (g p_t log p_t - (1 - p_t)).
            let d = s * qg * (gamma * pt * lpt - q) / total;
            g[plane + i] = d;
            g[i] = -d;
        }
    }
    Ok(((loss / f64::from(total)) as f32, grad))
}

/// Soft Dice loss of class 1 and its gradient w.r.t. the logits `[n, 2, h, w]`: per image
/// `1 - (2 sum p y + s) / (sum p + sum y + s)` with `p` class 1's softmax probability and
/// `s` = `smooth`, averaged over the images.
pub fn dice_loss(logits: &Tensor, labels: &[u8], smooth: f32) -> Result<(f32, Tensor)> {
    check_two_class(logits, labels, "dice loss")?;
    let plane = logits.plane();
    let n = logits.n as f64;
    let mut grad = logits.zeros_like();
    let mut loss = 0.0f64;
    let mut p = vec![0.0f32; plane];
    for b in 0..logits.n {
        let lab = &labels[b * plane..(b + 1) * plane];
        let z = logits.item(b);
        let (mut inter, mut sum) = (0.0f64, 0.0f64);
        for i in 0..plane {
            // p = sigmoid(z1 - z0), stable for either sign.
            let u = z[plane + i] - z[i];
            p[i] = if u >= 0.0 {
                1.0 / (1.0 + (-u).exp())
            } else {
                let e = u.exp();
                e / (1.0 + e)
            };
            let y = f64::from(u8::from(lab[i] != 0));
            inter += f64::from(p[i]) * y;
            sum += f64::from(p[i]) + y;
        }
        let (num, den) = (2.0 * inter + f64::from(smooth), sum + f64::from(smooth));
        loss += 1.0 - num / den;
        let g = grad.item_mut(b);
        for i in 0..plane {
            let y = f64::from(u8::from(lab[i] != 0));
            // dD/dp = -(2 y den - num) / den^2; dp/du = p (1 - p).
            let dp = -(2.0 * y * den - num) / (den * den) / n;
            let d = (dp * f64::from(p[i] * (1.0 - p[i]))) as f32;
            g[plane + i] = d;
            g[i] = -d;
        }
    }
    Ok(((loss / n) as f32, grad))
}

/// Dice + focal loss ([`dice_loss`] with [`DICE_SMOOTH`], [`focal_loss`] with
/// [`FOCAL_GAMMA`]): the paper's loss for each of its two outputs.
pub fn dice_focal_loss(logits: &Tensor, labels: &[u8]) -> Result<(f32, Tensor)> {
    let (fl, mut g) = focal_loss(logits, labels, FOCAL_GAMMA)?;
    let (dl, gd) = dice_loss(logits, labels, DICE_SMOOTH)?;
    g.add_assign(&gd);
    Ok((fl + dl, g))
}

/// What [`edge_aware_loss`] returns.
#[derive(Clone, Debug)]
pub struct EdgeAwareLoss {
    /// The total, `SEGMENTATION_WEIGHT * segmentation + EDGE_WEIGHT * edge`.
    pub loss: f32,
    /// Dice + focal of the segmentation logits.
    pub segmentation: f32,
    /// Dice + focal of the edge logits against [`edge_target`].
    pub edge: f32,
    /// The total's gradient w.r.t. the segmentation logits.
    pub dlogits: Tensor,
    /// The total's gradient w.r.t. the edge logits.
    pub dedge: Tensor,
}

/// EDRSNet's loss (see the module docs) for segmentation logits and edge logits (both
/// `[n, 2, h, w]`) and the masks `labels` (`n * h * w`, nonzero = class 1); the edge
/// target is [`edge_target`] of the labels at [`EDGE_RADIUS`].
pub fn edge_aware_loss(
    logits: &Tensor,
    edge_logits: &Tensor,
    labels: &[u8],
) -> Result<EdgeAwareLoss> {
    if edge_logits.shape() != logits.shape() {
        return Err(SegnetError::Config(format!(
            "edge logits {:?} and segmentation logits {:?} differ in shape",
            edge_logits.shape(),
            logits.shape()
        )));
    }
    check_two_class(logits, labels, "edge-aware loss")?;
    let edges = edge_target(labels, logits.w, logits.h, EDGE_RADIUS)?;
    let (seg, mut dlogits) = dice_focal_loss(logits, labels)?;
    let (edge, mut dedge) = dice_focal_loss(edge_logits, &edges)?;
    dlogits
        .data
        .iter_mut()
        .for_each(|v| *v *= SEGMENTATION_WEIGHT);
    dedge.data.iter_mut().for_each(|v| *v *= EDGE_WEIGHT);
    Ok(EdgeAwareLoss {
        loss: SEGMENTATION_WEIGHT * seg + EDGE_WEIGHT * edge,
        segmentation: seg,
        edge,
        dlogits,
        dedge,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_finite_differences() {
        let z: Vec<f32> = (0..16).map(|i| ((i * 7) % 5) as f32 * 0.4 - 0.8).collect();
        let logits = Tensor::from_vec(2, 2, 2, 2, z);
        let labels = [1, 0, 0, 0, 1, 1, 0, 1];
        let (_, g) = balanced_cross_entropy(&logits, &labels);
        for i in 0..logits.data.len() {
            let mut p = logits.clone();
            p.data[i] += 1e-2;
            let mut m = logits.clone();
            m.data[i] -= 1e-2;
            let fd = (balanced_cross_entropy(&p, &labels).0
                - balanced_cross_entropy(&m, &labels).0)
                / 2e-2;
            assert!((fd - g.data[i]).abs() < 1e-3, "{i}: {fd} vs {}", g.data[i]);
        }
    }

    #[test]
    fn weighted_gradient_matches_finite_differences() {
        let z: Vec<f32> = (0..16).map(|i| ((i * 3) % 7) as f32 * 0.3 - 0.9).collect();
        let logits = Tensor::from_vec(2, 2, 2, 2, z);
        let labels = [0, 0, 1, 0, 1, 1, 0, 1];
        let loss = |t: &Tensor| weighted_balanced_cross_entropy(t, &labels, 2.5);
        let (_, g) = loss(&logits);
        for i in 0..logits.data.len() {
            let mut p = logits.clone();
            p.data[i] += 1e-2;
            let mut m = logits.clone();
            m.data[i] -= 1e-2;
            let fd = (loss(&p).0 - loss(&m).0) / 2e-2;
            assert!((fd - g.data[i]).abs() < 1e-3, "{i}: {fd} vs {}", g.data[i]);
        }
    }

    #[test]
    fn negative_weight_scales_only_the_negative_pixels() {
        // Labels [1, 0, 0, 0]: beta = 0.75 for the positive, 0.25 (times w) for negatives.
        let logits = Tensor::zeros(1, 2, 2, 2);
        let (plain_loss, plain) = balanced_cross_entropy(&logits, &[1, 0, 0, 0]);
        let (loss, g) = weighted_balanced_cross_entropy(&logits, &[1, 0, 0, 0], 3.0);
        let ln2 = std::f32::consts::LN_2;
        assert!((loss - (0.75 * ln2 + 3.0 * 3.0 * 0.25 * ln2) / 4.0).abs() < 1e-6);
        // The positive pixel's gradient is unchanged; each negative one's is tripled.
        assert_eq!(g.data[4], plain.data[4]);
        for i in 5..8 {
            assert!((g.data[i] - 3.0 * plain.data[i]).abs() < 1e-7);
        }
        assert!(loss > plain_loss);
        // Weight 1 is the seeds' loss bit for bit.
        let (one, g1) = weighted_balanced_cross_entropy(&logits, &[1, 0, 0, 0], 1.0);
        assert_eq!((one.to_bits(), g1.data), (plain_loss.to_bits(), plain.data));
    }

    /// Centred differences (step 1e-2) of `loss` at `logits` against `grad`: each entry
    /// within `abs` + 0.5 % of its magnitude, and the same gradient 2 % off failing that
    /// somewhere.
    fn fd_check(logits: &Tensor, grad: &Tensor, abs: f32, loss: impl Fn(&Tensor) -> f32) {
        let ok = |fd: f32, a: f32| (fd - a).abs() <= abs + 5e-3 * a.abs();
        let mut caught = false;
        for i in 0..logits.data.len() {
            let mut p = logits.clone();
            p.data[i] += 1e-2;
            let mut m = logits.clone();
            m.data[i] -= 1e-2;
            let fd = (loss(&p) - loss(&m)) / 2e-2;
            assert!(ok(fd, grad.data[i]), "{i}: {fd} vs {}", grad.data[i]);
            caught |= !ok(fd, 1.02 * grad.data[i]);
        }
        assert!(caught, "a 2 % error would pass");
    }

    fn sample_logits(seed: usize) -> Tensor {
        let z: Vec<f32> = (0..2 * 2 * 3 * 4)
            .map(|i| ((i * 7 + seed) % 11) as f32 * 0.5 - 2.5)
            .collect();
        Tensor::from_vec(2, 2, 3, 4, z)
    }

    const SAMPLE_LABELS: [u8; 24] = [
        1, 1, 0, 0, 1, 0, 0, 0, 1, 1, 0, 0, //
        0, 0, 0, 0, 0, 1, 1, 0, 0, 1, 1, 1,
    ];

    #[test]
    fn focal_dice_and_edge_aware_gradients_match_finite_differences() {
        let logits = sample_logits(3);
        let lab = &SAMPLE_LABELS;
        for gamma in [0.0, 2.0] {
            let (_, g) = focal_loss(&logits, lab, gamma).expect("valid");
            fd_check(&logits, &g, 2e-5, |t| {
                focal_loss(t, lab, gamma).expect("valid").0
            });
        }
        let (_, g) = dice_loss(&logits, lab, DICE_SMOOTH).expect("valid");
        fd_check(&logits, &g, 2e-5, |t| {
            dice_loss(t, lab, DICE_SMOOTH).expect("valid").0
        });
        let edge = sample_logits(5);
        let out = edge_aware_loss(&logits, &edge, lab).expect("valid");
        // Each output's gradient against differences of its own weighted term (the other
        // term is constant in it, and leaving it out keeps f32's rounding small).
        fd_check(&logits, &out.dlogits, 2e-5, |t| {
            SEGMENTATION_WEIGHT * edge_aware_loss(t, &edge, lab).expect("valid").segmentation
        });
        fd_check(&edge, &out.dedge, 1e-4, |t| {
            EDGE_WEIGHT * edge_aware_loss(&logits, t, lab).expect("valid").edge
        });
        let parts = SEGMENTATION_WEIGHT * out.segmentation + EDGE_WEIGHT * out.edge;
        assert!((out.loss - parts).abs() < 1e-6);
    }

    #[test]
    fn focal_with_gamma_zero_is_cross_entropy_and_dice_is_zero_when_exact() {
        let logits = sample_logits(1);
        let (fl, _) = focal_loss(&logits, &SAMPLE_LABELS, 0.0).expect("valid");
        let plane = logits.plane();
        let mut ce = 0.0f64;
        for b in 0..2 {
            let z = logits.item(b);
            for i in 0..plane {
                let p1 = 1.0 / (1.0 + f64::from(z[i] - z[plane + i]).exp());
                let y = SAMPLE_LABELS[b * plane + i] != 0;
                ce -= if y { p1.ln() } else { (1.0 - p1).ln() };
            }
        }
        assert!(
            (f64::from(fl) - ce / 24.0).abs() < 1e-5,
            "{fl} vs {}",
            ce / 24.0
        );
        // Logits of +-30 reproduce the labels: Dice 0 (to f32), focal ~ 0.
        let exact = Tensor::from_vec(
            2,
            2,
            3,
            4,
            (0..48)
                .map(|i| {
                    let (b, c, p) = (i / 24, (i / 12) % 2, i % 12);
                    let y = SAMPLE_LABELS[b * 12 + p] != 0;
                    if (c == 1) == y { 30.0 } else { -30.0 }
                })
                .collect(),
        );
        assert!(
            dice_loss(&exact, &SAMPLE_LABELS, DICE_SMOOTH)
                .expect("valid")
                .0
                .abs()
                < 1e-6
        );
        assert!(focal_loss(&exact, &SAMPLE_LABELS, 2.0).expect("valid").0 < 1e-6);
        // Bad input is an error, not a panic.
        assert!(focal_loss(&exact, &SAMPLE_LABELS[..5], 2.0).is_err());
        assert!(dice_loss(&Tensor::zeros(1, 3, 2, 2), &[0; 4], 1.0).is_err());
        assert!(edge_aware_loss(&exact, &Tensor::zeros(2, 2, 3, 3), &SAMPLE_LABELS).is_err());
        assert!(edge_target(&[0; 7], 3, 2, 1).is_err());
        assert!(edge_target(&[], 0, 2, 1).is_err());
    }

    #[test]
    fn loss_kinds_round_trip_and_default_by_architecture() {
        for kind in LossKind::ALL {
            assert_eq!(LossKind::from_name(kind.name()), Some(kind));
        }
        assert_eq!(LossKind::for_arch(Arch::Edrsnet), LossKind::EdgeAware);
        for arch in Arch::ALL.into_iter().filter(|&a| a != Arch::Edrsnet) {
            assert_eq!(LossKind::for_arch(arch), LossKind::BalancedCrossEntropy);
        }
    }

    #[test]
    fn rare_class_is_weighted_up() {
        // One positive pixel in four: beta = 0.75 for it, 0.25 for the negatives.
        let logits = Tensor::zeros(1, 2, 2, 2);
        let (loss, g) = balanced_cross_entropy(&logits, &[1, 0, 0, 0]);
        let ln2 = std::f32::consts::LN_2;
        assert!((loss - (0.75 * ln2 + 3.0 * 0.25 * ln2) / 4.0).abs() < 1e-6);
        assert!(g.data[4].abs() > 2.9 * g.data[5].abs());
    }
}
