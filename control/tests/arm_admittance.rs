//! Protects the admittance law (`control/src/arm/admittance.rs`): its discrete step response
//! matches the analytic second-order solution, and in a closed loop with a stiff 1-D contact
//! (a position-servoed tool pressing on a spring surface) the filtered, heavily damped law
//! settles the contact force at the desired 10 N without the 3-36 N oscillation
//! measured with a naive loop, which this test also reproduces so it can fail.

use roboloop_control::arm::{AdmittanceAxis, AdmittanceParams};

#[test]
fn step_response_matches_the_analytic_solution() {
    let dt = 1e-4;
    let cases = [
        ("underdamped", 1.0, 20.0, 400.0),
        ("critical", 1.0, 40.0, 400.0),
        ("overdamped", 1.0, 100.0, 400.0),
        ("force regulator K = 0", 1.0, 200.0, 0.0),
    ];
    for (name, m, d, k) in cases {
        let params = AdmittanceParams {
            mass_kg: m,
            damping_nspm: d,
            stiffness_npm: k,
            filter_cutoff_hz: 1e9, // no filtering: the analytic law has none
            max_speed_mps: 1e9,
            max_offset_m: 1e9,
        };
        let mut axis = AdmittanceAxis::new(params.clone());
        let f = 10.0;
        let mut worst = 0.0_f64;
        let mut scale = 0.0_f64;
        for step in 1..=10_000 {
            let x = axis.step(f, 0.0, dt);
            let exact = AdmittanceAxis::analytic_step_response(&params, f, step as f64 * dt);
            worst = worst.max((x - exact).abs());
            scale = scale.max(exact.abs());
        }
        println!("{name}: worst error {:.2e} of peak {:.3e} m", worst, scale);
        assert!(worst < 5e-3 * scale, "{name}");
    }
}

/// A position-servoed tool (first-order lag, `tau`) pressing on a spring surface at z = 0
/// (`k` N/m, pushing +z); the admittance offset commands the tool along z (+ = out of the
/// surface). Returns the contact-force trace, one sample per `dt`.
fn press(params: AdmittanceParams, f_des_n: f64, k_npm: f64, dt: f64, secs: f64) -> Vec<f64> {
    let tau = 0.01;
    let mut axis = AdmittanceAxis::new(params);
    let start = 0.002; // 2 mm above the surface
    let mut z = start;
    let mut force = 0.0;
    let mut trace = Vec::new();
    // Sensor: a deterministic +-0.5 N ripple (a 37 Hz tone) on top of the contact force.
    for i in 0..(secs / dt) as usize {
        let noise = 0.5 * (i as f64 * dt * 37.0 * std::f64::consts::TAU).sin();
        let offset = axis.step(force + noise, f_des_n, dt);
        let cmd = start + offset;
        z += (cmd - z) * (1.0 - (-dt / tau).exp());
        force = (k_npm * -z).max(0.0);
        trace.push(force);
    }
    trace
}

#[test]
fn pressing_settles_at_the_desired_force_without_oscillating() {
    let dt = 1.0 / 240.0;
    let trace = press(AdmittanceParams::axial(), 10.0, 5e4, dt, 6.0);
    let tail = &trace[trace.len() - (1.0 / dt) as usize..];
    let (lo, hi) = tail
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &f| (a.min(f), b.max(f)));
    let peak = trace.iter().cloned().fold(0.0, f64::max);
    let first = trace.iter().position(|&f| f > 0.0).map(|i| i as f64 * dt);
    println!("tuned: contact at {first:?} s, peak {peak:.2} N, last second {lo:.2}-{hi:.2} N");
    assert!(lo > 9.0 && hi < 11.0, "settles within 10 % of 10 N");
    assert!(peak < 15.0, "overshoot bounded");
}

#[test]
fn naive_loop_oscillates() {
    // Light damping, no filter: what was measured oscillating between 3 and 36 N.
    let naive = AdmittanceParams {
        mass_kg: 1.0,
        damping_nspm: 50.0,
        stiffness_npm: 0.0,
        filter_cutoff_hz: 1e9,
        max_speed_mps: 0.2,
        max_offset_m: 0.1,
    };
    let dt = 1.0 / 240.0;
    let trace = press(naive, 10.0, 5e4, dt, 6.0);
    let tail = &trace[trace.len() - (1.0 / dt) as usize..];
    let (lo, hi) = tail
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &f| (a.min(f), b.max(f)));
    println!("naive: last second {lo:.2}-{hi:.2} N");
    assert!(hi - lo > 5.0, "the naive loop should oscillate: {lo}-{hi}");
}
