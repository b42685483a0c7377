//! Each layer's backward pass alone, entry by entry.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use roboloop_perception::segnet::layers::conv::{binarize_weights, sign};
use roboloop_perception::segnet::layers::{
    AdaptiveAvgPool, BatchNorm2d, Bilinear, Conv2d, ConvTranspose2d, DepthwiseConv2d, MaxPool2,
    MaxUnpool2, Relu, Relu6, Tanh, concat_channels, crop_top_left, pad_bottom_right,
    split_channels,
};
use roboloop_perception::segnet::{ParamStore, Tensor};

use super::common::*;

fn check_conv(k: usize, stride: usize, cin: usize, cout: usize, bias: bool) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut ps = ParamStore::default();
    let mut conv = Conv2d::new(&mut ps, &mut rng, "c", cin, cout, k, stride, false, bias);
    let x = random_tensor(&mut rng, 2, cin, 7, 6);
    let y = conv.forward(&ps, &x, true);
    let r: Vec<f32> = (0..y.data.len())
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let dy = Tensor::from_vec(y.n, y.c, y.h, y.w, r.clone());
    ps.zero_grad();
    let dx = conv.backward(&mut ps, &dy);
    let mut xv = x.data.clone();
    let (ps0, conv0) = (ps.clone(), conv.clone());
    check("conv dx", &mut xv, &dx.data, 1e-2, 2e-3, |v| {
        let mut c = conv0.clone();
        dot(
            &c.forward(&ps0, &Tensor::from_vec(2, cin, 7, 6, v.to_vec()), false),
            &r,
        )
    });
    let mut wv = ps.data(conv.weight).to_vec();
    let gw = ps.params[conv.weight.0].grad.clone();
    check("conv dW", &mut wv, &gw, 1e-2, 2e-3, |v| {
        let mut p = ps0.clone();
        p.get_mut(conv0.weight).data = v.to_vec();
        dot(&conv0.clone().forward(&p, &x, false), &r)
    });
    if let Some(b) = conv.bias {
        let mut bv = ps.data(b).to_vec();
        let gb = ps.params[b.0].grad.clone();
        check("conv db", &mut bv, &gb, 1e-2, 2e-3, |v| {
            let mut p = ps0.clone();
            p.get_mut(b).data = v.to_vec();
            dot(&conv0.clone().forward(&p, &x, false), &r)
        });
    }
}

#[test]
fn conv_3x3_stride_1_and_2_and_1x1() {
    check_conv(3, 1, 3, 4, false);
    check_conv(3, 2, 2, 3, true);
    check_conv(1, 1, 4, 3, true);
    check_conv(1, 2, 3, 2, false);
}

#[test]
fn binary_conv_scale_gradient_and_straight_through_rule() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut ps = ParamStore::default();
    let (cin, cout) = (3, 4);
    let mut conv = Conv2d::new(&mut ps, &mut rng, "b", cin, cout, 3, 1, true, false);
    // Spread the weights past +-1 so the STE mask matters.
    for v in &mut ps.get_mut(conv.weight).data {
        *v = 3.0 * *v + 0.1 * v.signum();
    }
    let x = random_tensor(&mut rng, 2, cin, 5, 5);
    let y = conv.forward(&ps, &x, true);
    let r: Vec<f32> = (0..y.data.len())
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let dy = Tensor::from_vec(y.n, y.c, y.h, y.w, r.clone());
    ps.zero_grad();
    let dx = conv.backward(&mut ps, &dy);
    let w = ps.data(conv.weight).to_vec();
    let gw = ps.params[conv.weight.0].grad.clone();

    // The same convolution, real-valued, on sign(x) with weights alpha sign(W).
    let mut ps_r = ParamStore::default();
    let mut real = Conv2d::new(&mut ps_r, &mut rng, "r", cin, cout, 3, 1, false, false);
    let (wb, alpha) = binarize_weights(&w, cout);
    ps_r.get_mut(real.weight).data = wb;
    let xs = Tensor::from_vec(2, cin, 5, 5, x.data.iter().map(|&v| sign(v)).collect());
    let yr = real.forward(&ps_r, &xs, true);
    assert_eq!(yr.data, y.data, "binary forward = real conv of the signs");
    ps_r.zero_grad();
    let dxs = real.backward(&mut ps_r, &dy);
    let gwb = ps_r.params[real.weight.0].grad.clone();
    for i in 0..x.data.len() {
        let want = if x.data[i].abs() <= 1.0 {
            dxs.data[i]
        } else {
            0.0
        };
        assert_eq!(dx.data[i], want, "STE input gradient at {i}");
    }
    // Finite differences that flip no sign see only the scale term; the rest is the STE
    // term alpha * gwb * 1{|W| <= 1}.
    let per = cin * 9;
    let ste: Vec<f32> = (0..w.len())
        .map(|i| {
            let pass = if w[i].abs() <= 1.0 { 1.0 } else { 0.0 };
            gw[i] - alpha[i / per] * gwb[i] * pass
        })
        .collect();
    let mut wv = w.clone();
    let (ps0, conv0) = (ps.clone(), conv.clone());
    check("binary dW scale term", &mut wv, &ste, 1e-3, 5e-3, |v| {
        let mut p = ps0.clone();
        p.get_mut(conv0.weight).data = v.to_vec();
        dot(&conv0.clone().forward(&p, &x, false), &r)
    });
}

#[test]
fn depthwise_conv() {
    for stride in [1, 2] {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut ps = ParamStore::default();
        let mut dw = DepthwiseConv2d::new(&mut ps, &mut rng, "d", 3, stride);
        let x = random_tensor(&mut rng, 2, 3, 6, 7);
        let y = dw.forward(&ps, &x, true);
        let r: Vec<f32> = (0..y.data.len())
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        ps.zero_grad();
        let dx = dw.backward(&mut ps, &Tensor::from_vec(y.n, y.c, y.h, y.w, r.clone()));
        let (ps0, dw0) = (ps.clone(), dw.clone());
        let mut xv = x.data.clone();
        check("depthwise dx", &mut xv, &dx.data, 1e-2, 2e-3, |v| {
            dot(
                &dw0.clone()
                    .forward(&ps0, &Tensor::from_vec(2, 3, 6, 7, v.to_vec()), false),
                &r,
            )
        });
        let mut wv = ps.data(dw.weight).to_vec();
        let gw = ps.params[dw.weight.0].grad.clone();
        check("depthwise dW", &mut wv, &gw, 1e-2, 2e-3, |v| {
            let mut p = ps0.clone();
            p.get_mut(dw0.weight).data = v.to_vec();
            dot(&dw0.clone().forward(&p, &x, false), &r)
        });
    }
}

#[test]
fn batch_norm_training_mode() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let mut ps = ParamStore::default();
    let mut bn = BatchNorm2d::new(&mut ps, "bn", 3);
    ps.get_mut(bn.gamma).data = vec![0.5, 1.5, -1.0];
    ps.get_mut(bn.beta).data = vec![0.1, -0.2, 0.3];
    let x = random_tensor(&mut rng, 2, 3, 3, 4);
    let y = bn.forward(&mut ps, &x, true);
    let r: Vec<f32> = (0..y.data.len())
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    ps.zero_grad();
    let dx = bn.backward(&mut ps, &Tensor::from_vec(y.n, y.c, y.h, y.w, r.clone()));
    let (ps0, bn0) = (ps.clone(), bn.clone());
    let mut xv = x.data.clone();
    check("bn dx", &mut xv, &dx.data, 1e-2, 5e-3, |v| {
        let mut p = ps0.clone();
        dot(
            &bn0.clone()
                .forward(&mut p, &Tensor::from_vec(2, 3, 3, 4, v.to_vec()), true),
            &r,
        )
    });
    for (id, what) in [(bn.gamma, "bn dgamma"), (bn.beta, "bn dbeta")] {
        let mut v0 = ps.data(id).to_vec();
        let g = ps.params[id.0].grad.clone();
        check(what, &mut v0, &g, 1e-2, 5e-3, |v| {
            let mut p = ps0.clone();
            p.get_mut(id).data = v.to_vec();
            dot(&bn0.clone().forward(&mut p, &x, true), &r)
        });
    }
}

fn check_unary(
    what: &str,
    x: &Tensor,
    f: impl Fn(&Tensor, bool) -> (Tensor, Box<dyn FnOnce(Tensor) -> Tensor>),
) {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let (y, back) = f(x, true);
    let r: Vec<f32> = (0..y.data.len())
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let dx = back(Tensor::from_vec(y.n, y.c, y.h, y.w, r.clone()));
    let mut xv = x.data.clone();
    check(what, &mut xv, &dx.data, 1e-3, 5e-3, |v| {
        dot(
            &f(&Tensor::from_vec(x.n, x.c, x.h, x.w, v.to_vec()), false).0,
            &r,
        )
    });
}

#[test]
fn activations_pooling_resizing_and_concat() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let x = random_tensor(&mut rng, 2, 3, 6, 8);
    check_unary("tanh", &x, |x, _| {
        let mut t = Tanh::default();
        let y = t.forward(x.clone(), true);
        (y, Box::new(move |d| t.backward(d)))
    });
    let x6 = Tensor::from_vec(2, 3, 6, 8, x.data.iter().map(|v| v * 5.0 + 2.0).collect());
    check_unary("relu6", &x6, |x, _| {
        let mut t = Relu6::default();
        let y = t.forward(x.clone(), true);
        (y, Box::new(move |d| t.backward(d)))
    });
    check_unary("maxpool", &x, |x, _| {
        let mut p = MaxPool2::default();
        let y = p.forward(x, true);
        (y, Box::new(move |d| p.backward(&d)))
    });
    for bins in [1, 2, 3, 6] {
        check_unary("adaptive avg pool", &x, move |x, _| {
            let mut p = AdaptiveAvgPool::new(bins);
            let y = p.forward(x);
            (y, Box::new(move |d| p.backward(&d)))
        });
    }
    for (ho, wo) in [(12, 16), (13, 5), (6, 8), (1, 1)] {
        check_unary("bilinear", &x, move |x, _| {
            let up = Bilinear::new(x.h, x.w, ho, wo);
            let y = up.forward(x);
            (y, Box::new(move |d| up.backward(&d)))
        });
    }
    // Concat then split is the identity on gradients.
    let a = random_tensor(&mut rng, 2, 2, 3, 3);
    let b = random_tensor(&mut rng, 2, 3, 3, 3);
    let cat = concat_channels(&[&a, &b]);
    let parts = split_channels(&cat, &[2, 3]);
    assert_eq!((&parts[0], &parts[1]), (&a, &b));
}

/// Max pooling that keeps its indices and the max-unpooling that uses them (SegNet's
/// decoder), on even and odd sizes (the odd row and column the pooling drops come back
/// as zeros with zero gradient); ReLU; and zero-padding / cropping (FCN's), each
/// within 0.2 % and failing a 1 % error.
#[test]
fn relu_unpooling_padding_and_cropping_within_a_fifth_of_a_percent() {
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    for (h, w) in [(6, 8), (7, 9)] {
        let x = random_tensor(&mut rng, 2, 3, h, w);
        // Pool then unpool: forward and backward through both.
        let mut pool = MaxPool2::default();
        let p = pool.forward(&x, false);
        assert_eq!(p.shape(), (2, 3, h / 2, w / 2));
        let mut unpool = MaxUnpool2::default();
        let u = unpool.forward(&p, &pool);
        assert_eq!(u.shape(), x.shape());
        let kept = u.data.iter().filter(|v| **v != 0.0).count();
        assert_eq!(kept, p.data.len(), "one value per window, at its maximum");
        for (i, &v) in u.data.iter().enumerate() {
            assert!(
                v == 0.0 || v == x.data[i],
                "unpooled value off its place at {i}"
            );
        }
        let r = large_weights(&mut rng, u.data.len());
        let dp = unpool.backward(&Tensor::from_vec(2, 3, h, w, r.clone()));
        let dx = pool.backward(&dp);
        check_strict("maxpool + unpool", &x, &dx, 8, |v| {
            let (mut pl, mut up) = (MaxPool2::default(), MaxUnpool2::default());
            let xv = Tensor::from_vec(2, 3, h, w, v.to_vec());
            let pv = pl.forward(&xv, false);
            dot(&up.forward(&pv, &pl), &r)
        });
        // Unpooling alone, with the pooling's indices held fixed: linear in its input.
        let pv = p.clone();
        let du = unpool.backward(&Tensor::from_vec(2, 3, h, w, r.clone()));
        let pool0 = pool.clone();
        check_strict("unpool", &pv, &du, 20, |v| {
            let mut up = MaxUnpool2::default();
            let t = Tensor::from_vec(pv.n, pv.c, pv.h, pv.w, v.to_vec());
            dot(&up.forward(&t, &pool0), &r)
        });
    }
    let x = random_tensor(&mut rng, 2, 3, 7, 9);
    let mut relu = Relu::default();
    let y = relu.forward(x.clone(), true);
    let r = large_weights(&mut rng, y.data.len());
    let dx = relu.backward(Tensor::from_vec(2, 3, 7, 9, r.clone()));
    check_strict("relu", &x, &dx, 10, |v| {
        let t = Tensor::from_vec(2, 3, 7, 9, v.to_vec());
        dot(&Relu::default().forward(t, false), &r)
    });
    let padded = pad_bottom_right(&x, 8, 12);
    assert_eq!(crop_top_left(&padded, 7, 9), x, "crop undoes the padding");
    let r = large_weights(&mut rng, 2 * 3 * 8 * 12);
    let dx = crop_top_left(&Tensor::from_vec(2, 3, 8, 12, r.clone()), 7, 9);
    check_strict("pad", &x, &dx, 20, |v| {
        let t = Tensor::from_vec(2, 3, 7, 9, v.to_vec());
        dot(&pad_bottom_right(&t, 8, 12), &r)
    });
    let big = random_tensor(&mut rng, 2, 3, 8, 12);
    let r = large_weights(&mut rng, x.data.len());
    let dbig = pad_bottom_right(&Tensor::from_vec(2, 3, 7, 9, r.clone()), 8, 12);
    let mut bv = big.data.clone();
    check("crop", &mut bv, &dbig.data, 1e-3, 2e-3, |v| {
        let t = Tensor::from_vec(2, 3, 8, 12, v.to_vec());
        dot(&crop_top_left(&t, 7, 9), &r)
    });
}

/// One parameterised layer's forward pass, for [`check_layer`].
type Forward<'a> = &'a dyn Fn(&ParamStore, &Tensor) -> Tensor;

/// Checks a layer's input gradient `dx` and the gradients it left in `ps` for `params`
/// against finite differences of `L = sum r_i y_i`, within 0.2 %.
fn check_layer(
    what: &str,
    ps: &ParamStore,
    params: &[roboloop_perception::segnet::ParamId],
    x: &Tensor,
    dx: &Tensor,
    r: &[f32],
    fwd: Forward,
) {
    let mut xv = x.data.clone();
    check(&format!("{what} dx"), &mut xv, &dx.data, 1e-2, 2e-3, |v| {
        dot(
            &fwd(ps, &Tensor::from_vec(x.n, x.c, x.h, x.w, v.to_vec())),
            r,
        )
    });
    for &id in params {
        let mut v0 = ps.data(id).to_vec();
        let g = ps.params[id.0].grad.clone();
        let name = ps.params[id.0].name.clone();
        check(&format!("{what} {name}"), &mut v0, &g, 1e-2, 2e-3, |v| {
            let mut p = ps.clone();
            p.get_mut(id).data = v.to_vec();
            dot(&fwd(&p, x), r)
        });
    }
}

/// A direct (loop) dilated convolution, the reference for [`Conv2d::with_dilation`].
#[allow(clippy::too_many_arguments)] // reason: the convolution's geometry
fn naive_conv(
    x: &Tensor,
    w: &[f32],
    cout: usize,
    k: usize,
    stride: usize,
    pad: usize,
    d: usize,
    groups_depthwise: bool,
) -> Tensor {
    let span = d * (k - 1) + 1;
    let ho = (x.h + 2 * pad - span) / stride + 1;
    let wo = (x.w + 2 * pad - span) / stride + 1;
    let mut y = Tensor::zeros(x.n, cout, ho, wo);
    for b in 0..x.n {
        for co in 0..cout {
            let cis: Vec<usize> = if groups_depthwise {
                vec![co]
            } else {
                (0..x.c).collect()
            };
            for oy in 0..ho {
                for ox in 0..wo {
                    let mut s = 0.0f32;
                    for (j, &ci) in cis.iter().enumerate() {
                        let wj = if groups_depthwise { 0 } else { j };
                        for ky in 0..k {
                            for kx in 0..k {
                                let iy = (oy * stride + ky * d) as isize - pad as isize;
                                let ix = (ox * stride + kx * d) as isize - pad as isize;
                                if iy < 0 || ix < 0 || iy >= x.h as isize || ix >= x.w as isize {
                                    continue;
                                }
                                let wv = w[((co * cis.len().max(1) + wj) * k + ky) * k + kx];
                                let wv = if groups_depthwise {
                                    w[(co * k + ky) * k + kx]
                                } else {
                                    wv
                                };
                                s += wv * x.item(b)[(ci * x.h + iy as usize) * x.w + ix as usize];
                            }
                        }
                    }
                    y.data[((b * cout + co) * ho + oy) * wo + ox] = s;
                }
            }
        }
    }
    y
}

fn random_r(rng: &mut ChaCha8Rng, y: &Tensor) -> Vec<f32> {
    (0..y.data.len())
        .map(|_| rng.random_range(-1.0..1.0))
        .collect()
}

fn close(a: &Tensor, b: &Tensor, what: &str) {
    assert_eq!(a.shape(), b.shape(), "{what} shape");
    for (i, (p, q)) in a.data.iter().zip(&b.data).enumerate() {
        assert!((p - q).abs() < 1e-4, "{what}[{i}]: {p} vs {q}");
    }
}

/// Dilated (atrous) dense and depthwise 3x3 convolutions, DeepLab's: the forward pass
/// matches a direct loop (taps `d` apart, padding `d`, same size at stride 1), and the
/// backward passes agree with finite differences within 0.2 %, at dilations 2 and 3 and
/// strides 1 and 2, on a 9 x 8 map (so the rate-3 taps fall both inside and outside).
#[test]
fn dilated_dense_and_depthwise_convolutions() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    for (d, stride, bias) in [(2, 1, false), (3, 1, true), (2, 2, false)] {
        let mut ps = ParamStore::default();
        let mut conv =
            Conv2d::new(&mut ps, &mut rng, "a", 3, 4, 3, stride, false, bias).with_dilation(d);
        assert_eq!((conv.dilation, conv.pad), (d, d));
        let x = random_tensor(&mut rng, 2, 3, 9, 8);
        let y = conv.forward(&ps, &x, true);
        if stride == 1 {
            assert_eq!((y.h, y.w), (9, 8), "atrous 3x3 keeps the size");
        }
        let mut want = naive_conv(&x, ps.data(conv.weight), 4, 3, stride, d, d, false);
        if let Some(b) = conv.bias {
            ps.get_mut(b).data = vec![0.1, -0.2, 0.3, 0.0];
            want = naive_conv(&x, ps.data(conv.weight), 4, 3, stride, d, d, false);
            let bv = ps.data(b).to_vec();
            for (i, v) in want.data.iter_mut().enumerate() {
                *v += bv[(i / (want.h * want.w)) % 4];
            }
        }
        let y = conv.forward(&ps, &x, true);
        close(&y, &want, "atrous conv forward");
        let r = random_r(&mut rng, &y);
        ps.zero_grad();
        let dx = conv.backward(&mut ps, &Tensor::from_vec(y.n, y.c, y.h, y.w, r.clone()));
        let mut ids = vec![conv.weight];
        ids.extend(conv.bias);
        let c0 = conv.clone();
        check_layer("atrous conv", &ps, &ids, &x, &dx, &r, &|p, v| {
            c0.clone().forward(p, v, false)
        });

        let mut ps = ParamStore::default();
        let mut dw = DepthwiseConv2d::new(&mut ps, &mut rng, "d", 3, stride).with_dilation(d);
        let y = dw.forward(&ps, &x, true);
        close(
            &y,
            &naive_conv(&x, ps.data(dw.weight), 3, 3, stride, d, d, true),
            "atrous depthwise forward",
        );
        let r = random_r(&mut rng, &y);
        ps.zero_grad();
        let dx = dw.backward(&mut ps, &Tensor::from_vec(y.n, y.c, y.h, y.w, r.clone()));
        let d0 = dw.clone();
        check_layer(
            "atrous depthwise",
            &ps,
            &[dw.weight],
            &x,
            &dx,
            &r,
            &|p, v| d0.clone().forward(p, v, false),
        );
    }
    // Dilation 1 is the plain layer, bit for bit.
    let mut ps = ParamStore::default();
    let x = random_tensor(&mut rng, 1, 3, 7, 6);
    let mut plain = Conv2d::new(&mut ps, &mut rng, "p", 3, 2, 3, 1, false, false);
    let mut one = plain.clone().with_dilation(1);
    assert_eq!(plain.forward(&ps, &x, false), one.forward(&ps, &x, false));
}

/// The transposed convolution: its forward pass is the adjoint of the [`Conv2d`] with the
/// same weights (`<T x, y> = <x, C y>`), its output size is `(h - 1) s - 2 p + k`, its
/// backward agrees with finite differences within 0.2 % (random weights, with a bias,
/// kernels 4 / stride 2 / padding 1 and 3 / 2 / 1), and the bilinear initialisation
/// reproduces [`Bilinear`] 2x and 4x away from the border.
#[test]
fn transposed_convolution_and_its_bilinear_initialisation() {
    let mut rng = ChaCha8Rng::seed_from_u64(10);
    for (k, s, p, bias) in [(4, 2, 1, true), (3, 2, 1, false), (32, 16, 8, false)] {
        let mut ps = ParamStore::default();
        let mut t = ConvTranspose2d::new(&mut ps, &mut rng, "t", 3, 2, k, s, p, bias);
        if let Some(b) = t.bias {
            ps.get_mut(b).data = vec![0.2, -0.1];
        }
        let x = random_tensor(&mut rng, 2, 3, 3, 4);
        let y = t.forward(&ps, &x, true);
        assert_eq!(
            (y.n, y.c, y.h, y.w),
            (2, 2, 2 * s - 2 * p + k, 3 * s - 2 * p + k)
        );
        // Adjoint: the conv from 2 to 3 channels with the same [3, 2, k, k] weights.
        let mut cps = ParamStore::default();
        let mut conv = Conv2d::new(&mut cps, &mut rng, "c", 2, 3, k, s, false, false);
        conv.pad = p;
        cps.get_mut(conv.weight).data = ps.data(t.weight).to_vec();
        let z = random_tensor(&mut rng, 2, 2, y.h, y.w);
        let cz = conv.forward(&cps, &z, false);
        assert_eq!(cz.shape(), x.shape());
        let mut ty = y.clone();
        if let Some(b) = t.bias {
            let bv = ps.data(b).to_vec();
            for (i, v) in ty.data.iter_mut().enumerate() {
                *v -= bv[(i / (y.h * y.w)) % 2];
            }
        }
        let (lhs, rhs) = (dot(&ty, &z.data), dot(&x, &cz.data));
        assert!(
            (lhs - rhs).abs() < 1e-3 * lhs.abs().max(1.0),
            "adjoint: {lhs} vs {rhs}"
        );
        let r = random_r(&mut rng, &y);
        ps.zero_grad();
        let dx = t.backward(&mut ps, &Tensor::from_vec(y.n, y.c, y.h, y.w, r.clone()));
        let mut ids = vec![t.weight];
        ids.extend(t.bias);
        let t0 = t.clone();
        check_layer("transposed conv", &ps, &ids, &x, &dx, &r, &|p, v| {
            t0.clone().forward(p, v, false)
        });
    }
    let x = random_tensor(&mut rng, 1, 2, 5, 6);
    for f in [2, 4, 16] {
        let mut ps = ParamStore::default();
        let mut up = ConvTranspose2d::bilinear(&mut ps, "u", 2, f);
        let y = up.forward(&ps, &x, false);
        assert_eq!((y.h, y.w), (5 * f, 6 * f));
        let b = Bilinear::new(5, 6, 5 * f, 6 * f).forward(&x);
        let m = f / 2;
        for c in 0..2 {
            for oy in m..5 * f - m {
                for ox in m..6 * f - m {
                    let i = (c * 5 * f + oy) * 6 * f + ox;
                    assert!(
                        (y.data[i] - b.data[i]).abs() < 1e-5,
                        "{f}x at ({oy}, {ox}): {} vs {}",
                        y.data[i],
                        b.data[i]
                    );
                }
            }
        }
    }
}

/// Global average pooling broadcast back (DeepLab's image-pooling branch): pool to 1 x 1,
/// resize 1 x 1 to the map (a broadcast), both directions within 0.2 %.
#[test]
fn global_pooling_and_broadcast() {
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let x = random_tensor(&mut rng, 2, 3, 5, 7);
    let mut pool = AdaptiveAvgPool::new(1);
    let g = pool.forward(&x);
    assert_eq!(g.shape(), (2, 3, 1, 1));
    let up = Bilinear::new(1, 1, 5, 7);
    let b = up.forward(&g);
    for (i, v) in b.data.iter().enumerate() {
        assert_eq!(*v, g.data[i / 35], "broadcast");
    }
    let r = large_weights(&mut rng, b.data.len());
    let dx = pool.backward(&up.backward(&Tensor::from_vec(2, 3, 5, 7, r.clone())));
    check_strict("pool + broadcast", &x, &dx, 0, |v| {
        let t = Tensor::from_vec(2, 3, 5, 7, v.to_vec());
        dot(&up.forward(&AdaptiveAvgPool::new(1).forward(&t)), &r)
    });
    let gs = random_tensor(&mut rng, 2, 3, 1, 1);
    let dg = up.backward(&Tensor::from_vec(2, 3, 5, 7, r.clone()));
    check_strict("broadcast", &gs, &dg, 4, |v| {
        dot(&up.forward(&Tensor::from_vec(2, 3, 1, 1, v.to_vec())), &r)
    });
}
