//! Seeded random streams: one independent ChaCha8 stream per named component.
//!
//! Drake's rule: a caller who wants randomness must populate the seed. Every component
//! (obstacle jitter, light scaling, camera noise...) draws from `stream(seed, name)`, so
//! adding a new consumer never changes the numbers an existing one sees.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use sha2::{Digest, Sha256};

/// The random stream of component `name` for run seed `seed`.
pub fn stream(seed: u64, name: &str) -> ChaCha8Rng {
    let digest = Sha256::digest(name.as_bytes());
    let mut id = [0u8; 8];
    id.copy_from_slice(&digest[..8]);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(u64::from_le_bytes(id));
    rng
}

/// A standard normal draw (Box-Muller, one of the pair).
pub fn standard_normal(rng: &mut impl rand::Rng) -> f64 {
    let u1: f64 = rng.random::<f64>().max(1e-300);
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_repeatable_and_independent() {
        let a: u64 = stream(7, "a").random();
        let a2: u64 = stream(7, "a").random();
        let b: u64 = stream(7, "b").random();
        let a8: u64 = stream(8, "a").random();
        assert_eq!(a, a2);
        assert_ne!(a, b);
        assert_ne!(a, a8);
    }
}
