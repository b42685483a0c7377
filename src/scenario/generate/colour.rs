//! Colours for generated worlds: HSV draws over the whole range, colours close to another,
//! and the colour of a black body at a temperature.

use rand::Rng;

/// Linear RGB of hue `h` (turns), saturation `s` and value `v`, all in [0, 1].
pub fn hsv(h: f64, s: f64, v: f64) -> [f32; 3] {
    let h6 = (h.rem_euclid(1.0)) * 6.0;
    let c = v * s;
    let x = c * (1.0 - ((h6 % 2.0) - 1.0).abs());
    let (r, g, b) = match h6 as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [(r + m) as f32, (g + m) as f32, (b + m) as f32]
}

/// Any colour: hue uniform, saturation in [0, `max_saturation`], value in `value`.
pub fn any(rng: &mut impl Rng, max_saturation: f64, value: [f64; 2]) -> [f32; 3] {
    hsv(
        rng.random::<f64>(),
        max_saturation * rng.random::<f64>(),
        rng.random_range(value[0]..=value[1]),
    )
}

/// A colour within `spread` of `base` per channel, clamped to [0, 1].
pub fn near(rng: &mut impl Rng, base: [f32; 3], spread: f64) -> [f32; 3] {
    base.map(|c| (f64::from(c) + rng.random_range(-spread..=spread)).clamp(0.0, 1.0) as f32)
}

/// `c` scaled by `k` (a darker or lighter shade), clamped to [0, 1].
pub fn shade(c: [f32; 3], k: f64) -> [f32; 3] {
    c.map(|v| (f64::from(v) * k).clamp(0.0, 1.0) as f32)
}

/// The colour of a black body at `kelvin` (1000-40000 K), normalised so its largest
/// channel is 1: Tanner Helland's fit to the CIE 1964 10-degree colour-matching data,
/// taken as linear RGB.
pub fn blackbody(kelvin: f64) -> [f32; 3] {
    let t = kelvin.clamp(1000.0, 40000.0) / 100.0;
    let r = if t <= 66.0 {
        255.0
    } else {
        329.698_727_446 * (t - 60.0).powf(-0.133_204_759_2)
    };
    let g = if t <= 66.0 {
        99.470_802_586_1 * t.ln() - 161.119_568_166_1
    } else {
        288.122_169_528_3 * (t - 60.0).powf(-0.075_514_849_2)
    };
    let b = if t >= 66.0 {
        255.0
    } else if t <= 19.0 {
        0.0
    } else {
        138.517_731_223_1 * (t - 10.0).ln() - 305.044_792_730_7
    };
    let rgb = [r, g, b].map(|c: f64| c.clamp(0.0, 255.0) / 255.0);
    let max = rgb.iter().copied().fold(f64::MIN, f64::max).max(1e-9);
    rgb.map(|c| (c / max) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn warm_light_is_red_and_daylight_is_near_white() {
        let warm = blackbody(2700.0);
        assert_eq!(warm[0], 1.0);
        assert!(warm[2] < 0.5, "{warm:?}");
        let day = blackbody(6500.0);
        assert!(day.iter().all(|&c| c > 0.9), "{day:?}");
    }

    #[test]
    fn hsv_covers_the_primaries() {
        assert_eq!(hsv(0.0, 1.0, 1.0), [1.0, 0.0, 0.0]);
        assert_eq!(hsv(0.5, 1.0, 1.0), [0.0, 1.0, 1.0]);
        assert_eq!(hsv(0.5, 0.0, 0.5), [0.5, 0.5, 0.5]);
    }
}
