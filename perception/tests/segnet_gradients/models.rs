//! Whole models end to end.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use roboloop_perception::segnet::{Model, ModelConfig, Tensor};

use super::common::*;

/// One whole-model finite-difference comparison: the parameter, the centred difference
/// (Richardson-extrapolated from steps `EPS` and `EPS / 2`, so truncation is O(eps^4) and
/// the steps can be large enough for f32's rounding), the analytic gradient, and whether
/// the two steps disagree by more than 1 % (a kink straddled: max pooling, ReLU6).
struct Entry {
    name: String,
    fd: f64,
    analytic: f64,
    kink: bool,
}

const EPS: f32 = 1e-2;

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / 1.0f64.max(a.abs()).max(b.abs())
}

/// Three entries (first, middle, last) of every trainable tensor of `config`'s model.
fn whole_model_entries(config: ModelConfig) -> Vec<Entry> {
    whole_model_entries_at(config, EPS)
}

/// [`whole_model_entries`] with steps `eps` and `eps / 2`.
fn whole_model_entries_at(config: ModelConfig, eps: f32) -> Vec<Entry> {
    whole_model_entries_sized(config, eps, 24, 32)
}

/// [`whole_model_entries_at`] on a batch of two `h x w` images.
fn whole_model_entries_sized(config: ModelConfig, eps: f32, h: usize, w: usize) -> Vec<Entry> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut model = Model::new(config, 7).expect("valid config");
    let x = random_tensor(&mut rng, 2, 3, h, w);
    let y = model.forward(&x, true);
    assert_eq!(y.shape(), (2, 2, h, w));
    let r: Vec<f32> = (0..y.data.len())
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    // A model with an edge head (EDRSNet) gets `sum r2_i e_i` of its edge logits too.
    let r2: Option<Vec<f32>> = model.edge_logits().map(|e| {
        (0..e.data.len())
            .map(|_| rng.random_range(-1.0..1.0))
            .collect()
    });
    model.params.zero_grad();
    let dy = Tensor::from_vec(2, 2, h, w, r.clone());
    match &r2 {
        Some(r2) => model
            .backward_with_edge(&dy, &Tensor::from_vec(2, 2, h, w, r2.clone()))
            .expect("edge head"),
        None => model.backward(&dy),
    }
    let loss = |m: &Model| {
        let mut m = m.clone();
        let y = dot(&m.forward(&x, true), &r);
        match (&r2, m.edge_logits()) {
            (Some(r2), Some(e)) => y + dot(e, r2),
            _ => y,
        }
    };
    let mut out = Vec::new();
    for idx in 0..model.params.params.len() {
        let p = &model.params.params[idx];
        if !p.trainable {
            continue;
        }
        let n = p.data.len();
        let mut picks = vec![0, n / 2, n - 1];
        picks.dedup();
        for j in picks {
            let fd = |eps: f32| {
                let mut m = model.clone();
                m.params.params[idx].data[j] += eps;
                let up = loss(&m);
                m.params.params[idx].data[j] -= 2.0 * eps;
                let down = loss(&m);
                (up - down) / (2.0 * f64::from(eps))
            };
            let (coarse, fine) = (fd(eps), fd(eps / 2.0));
            out.push(Entry {
                name: format!("{}[{j}]", p.name),
                fd: (4.0 * fine - coarse) / 3.0,
                analytic: f64::from(model.params.params[idx].grad[j]),
                kink: relative(coarse, fine) > 1e-2,
            });
        }
    }
    out
}

/// The tanh network end to end: every sampled entry of every trainable tensor agrees
/// within 0.5 % (relative, or absolute below 1), but for at most 3 % that straddle a max
/// pooling kink; and the same comparison against gradients 1 % off fails, so an error of
/// 1 % anywhere in the backward pass fails this test (tried: batch norm's gamma gradient
/// scaled by 1.01 fails it at `stem.bn.gamma[0]`, 0.96 % off).
#[test]
fn whole_real_segnet_agrees_with_finite_differences_within_half_a_percent() {
    let entries = whole_model_entries(ModelConfig::real_segnet(2));
    let kinks = entries.iter().filter(|e| e.kink).count();
    assert!(
        kinks * 100 <= entries.len() * 3,
        "{kinks} of {} entries straddle a kink",
        entries.len()
    );
    let smooth: Vec<&Entry> = entries.iter().filter(|e| !e.kink).collect();
    for e in &smooth {
        let err = relative(e.fd, e.analytic);
        assert!(
            err < 5e-3,
            "{}: finite difference {:.6}, analytic {:.6} ({:.2} %)",
            e.name,
            e.fd,
            e.analytic,
            100.0 * err
        );
    }
    // A backward 1 % off: the entries with a gradient of magnitude 1 or more (where the
    // tolerance is relative) all see it.
    let large: Vec<&&Entry> = smooth.iter().filter(|e| e.analytic.abs() >= 1.0).collect();
    assert!(large.len() >= 20, "only {} large entries", large.len());
    for e in large {
        assert!(
            relative(e.fd, 1.01 * e.analytic) > 5e-3,
            "{}: a 1 % error would pass",
            e.name
        );
    }
}

/// The ReLU6 network: with random weights many units sit within a step of a ReLU6 kink
/// (about half the sampled entries are flagged), and some straddled kinks go unflagged
/// (both steps cross them), so its check is statistical: at least 85 % of the unflagged
/// entries within 1 %. Its layers are each checked entry by entry above (within 0.2-0.5 %).
#[test]
fn whole_irdc_agrees_with_finite_differences_where_no_kink_is_straddled() {
    let entries = whole_model_entries(ModelConfig::irdc(2));
    let smooth: Vec<&Entry> = entries.iter().filter(|e| !e.kink).collect();
    let good = smooth
        .iter()
        .filter(|e| relative(e.fd, e.analytic) < 1e-2)
        .count();
    assert!(
        smooth.len() * 3 >= entries.len() && good * 100 >= smooth.len() * 85,
        "{good} of {} unflagged entries agree ({} sampled)",
        smooth.len(),
        entries.len()
    );
}

/// The median of `v` (not empty).
fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// SegNet and the three FCNs end to end (width 2, 24 x 32; the FCNs pad it to 32 x 32).
/// ReLU and max pooling make these piecewise linear, and at the whole-model check's
/// usual 1e-2 step most sampled entries straddle a kink (86 % for SegNet), so the step
/// here is 1e-3 (f32 rounding then costs a few 0.1 %), and the check is statistical, as
/// for the ReLU6 network: at least half the entries unflagged, at least 80 % of those
/// within 1 %, and the median relative error of the unflagged entries of magnitude 1 or
/// more below 0.3 %, which the same gradients 1 % off do not meet. Each of their layers
/// is checked entry by entry above (within 0.2-0.5 %).
#[test]
fn whole_segnet_and_fcns_agree_with_finite_differences_where_no_kink_is_straddled() {
    for config in [
        ModelConfig::segnet(2),
        ModelConfig::fcn32s(2),
        ModelConfig::fcn16s(2),
        ModelConfig::fcn8s(2),
    ] {
        let name = config.arch.name();
        let entries = whole_model_entries_at(config, 1e-3);
        let smooth: Vec<&Entry> = entries.iter().filter(|e| !e.kink).collect();
        let good = smooth
            .iter()
            .filter(|e| relative(e.fd, e.analytic) < 1e-2)
            .count();
        assert!(
            smooth.len() * 2 >= entries.len() && good * 100 >= smooth.len() * 80,
            "{name}: {good} of {} unflagged entries agree ({} sampled)",
            smooth.len(),
            entries.len()
        );
        let large: Vec<&&Entry> = smooth.iter().filter(|e| e.analytic.abs() >= 1.0).collect();
        assert!(
            large.len() >= 20,
            "{name}: only {} large entries",
            large.len()
        );
        let med = median(large.iter().map(|e| relative(e.fd, e.analytic)).collect());
        let off = median(
            large
                .iter()
                .map(|e| relative(e.fd, 1.01 * e.analytic))
                .collect(),
        );
        assert!(
            med < 3e-3 && off >= 3e-3,
            "{name}: median error {:.3} %, {:.3} % for gradients 1 % off",
            100.0 * med,
            100.0 * off
        );
    }
}

/// IRDC-Net as published and DeepLabv3+-lite end to end (width 2; DeepLabv3+ on 24 x 32,
/// IRDC-Net on 64 x 64, since at 24 x 32, padded to 32 x 32, its stride-32 batch norms see
/// one value per image and carry no gradient). These are 17-block MobileNetV2s, about 55
/// batch norms deep, with ReLU6 and ReLU kinks; with random weights their early layers'
/// gradients reach 10^3, and step 1e-3 both straddles kinks and meets f32 rounding, so
/// fewer entries come out clean than for the shallower networks (measured: DeepLabv3+
/// 214 of 521 unflagged, 190 of those within 1 %; IRDC-Net 225 of 465, 179). The check is
/// on what stays sharp: at least a third unflagged, three quarters of those within 1 %,
/// and the median of `finite difference / analytic` over the unflagged entries of
/// magnitude 1 or more within 0.25 % of 1 (measured 0.99999 and 1.00007), which the
/// same gradients 1 % off (median 0.99) do not meet. Every layer they are built from is
/// checked entry by entry above, within 0.2-0.5 %.
#[test]
fn whole_irdc_net_and_deeplabv3plus_agree_with_finite_differences() {
    for (config, h, w) in [
        (ModelConfig::deeplabv3plus(2), 24, 32),
        (ModelConfig::irdc_net(2), 64, 64),
    ] {
        let name = config.arch.name();
        let entries = whole_model_entries_sized(config, 1e-3, h, w);
        let smooth: Vec<&Entry> = entries.iter().filter(|e| !e.kink).collect();
        let good = smooth
            .iter()
            .filter(|e| relative(e.fd, e.analytic) < 1e-2)
            .count();
        let large: Vec<&&Entry> = smooth.iter().filter(|e| e.analytic.abs() >= 1.0).collect();
        let ratio = median(large.iter().map(|e| e.fd / e.analytic).collect());
        let off = median(large.iter().map(|e| e.fd / (1.01 * e.analytic)).collect());
        eprintln!(
            "{name}: {} sampled, {} unflagged, {good} within 1 %, {} large, median ratio {ratio:.5} ({off:.5} at 1 % off)",
            entries.len(),
            smooth.len(),
            large.len(),
        );
        assert!(
            smooth.len() * 3 >= entries.len() && good * 4 >= smooth.len() * 3,
            "{name}: {good} of {} unflagged entries agree ({} sampled)",
            smooth.len(),
            entries.len()
        );
        assert!(
            large.len() >= 20,
            "{name}: only {} large entries",
            large.len()
        );
        assert!(
            (ratio - 1.0).abs() < 2.5e-3 && (off - 1.0).abs() >= 2.5e-3,
            "{name}: median ratio {ratio:.5}, {off:.5} for gradients 1 % off"
        );
    }
}

/// EDRSNet end to end (width 2, at 96 x 128, a road frame's size: at 24 x 32 its context
/// branch would end at 1 x 1, where batch norm over a batch of 2 makes everything before
/// the LDAPPM's last convolution all but constant), with the edge head's logits in the
/// loss too (`L = sum r_i y_i + sum r2_i e_i`), so the
/// training-only branch's backward is checked with the rest. ReLU makes it piecewise
/// linear, so the check is the SegNet/FCN one: step 1e-3, at least half the entries
/// unflagged, 80 % of those within 1 %, the median error of the large ones under 0.3 %,
/// which gradients 1 % off do not meet; and the edge head's own weights are among the
/// large entries that pass. (Tried: the LDAPPM's output gradient, or the edge head's
/// input gradient, scaled by 1.01 fails it.)
#[test]
fn whole_edrsnet_with_its_edge_head_agrees_with_finite_differences() {
    let entries = whole_model_entries_sized(ModelConfig::edrsnet(2), 1e-3, 96, 128);
    let smooth: Vec<&Entry> = entries.iter().filter(|e| !e.kink).collect();
    let good = smooth
        .iter()
        .filter(|e| relative(e.fd, e.analytic) < 1e-2)
        .count();
    assert!(
        smooth.len() * 2 >= entries.len() && good * 100 >= smooth.len() * 80,
        "{good} of {} unflagged entries agree ({} sampled)",
        smooth.len(),
        entries.len()
    );
    let large: Vec<&&Entry> = smooth.iter().filter(|e| e.analytic.abs() >= 1.0).collect();
    assert!(large.len() >= 20, "only {} large entries", large.len());
    let med = median(large.iter().map(|e| relative(e.fd, e.analytic)).collect());
    let off = median(
        large
            .iter()
            .map(|e| relative(e.fd, 1.01 * e.analytic))
            .collect(),
    );
    assert!(
        med < 3e-3 && off >= 3e-3,
        "median error {:.3} %, {:.3} % for gradients 1 % off",
        100.0 * med,
        100.0 * off
    );
    let edge_head: Vec<&&Entry> = large
        .iter()
        .copied()
        .filter(|e| e.name.starts_with("edge_head."))
        .collect();
    assert!(!edge_head.is_empty(), "no large edge-head entry");
    for e in edge_head {
        assert!(
            relative(e.fd, e.analytic) < 3e-3,
            "{}: finite difference {:.6}, analytic {:.6}",
            e.name,
            e.fd,
            e.analytic
        );
    }
}
