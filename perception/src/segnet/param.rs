//! Named parameters in one store, so that saving, loading and the optimiser walk a flat
//! list instead of the network's structure.
//!
//! Layers hold a [`ParamId`] into the [`ParamStore`]; forward passes read values, backward
//! passes add into gradients. Batch-norm running statistics live here too as
//! non-trainable entries, so a saved file is the whole model state.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Index of a parameter in its [`ParamStore`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ParamId(pub usize);

/// One named tensor of model state.
#[derive(Clone, Debug, PartialEq)]
pub struct Param {
    /// Dotted name, e.g. `enc.s2.b0.conv1.weight`.
    pub name: String,
    /// Shape, e.g. `[cout, cin, k, k]` for a convolution weight.
    pub shape: Vec<usize>,
    /// Values.
    pub data: Vec<f32>,
    /// Gradient (same length as `data`; empty when not trainable).
    pub grad: Vec<f32>,
    /// Whether the optimiser updates it (false for running statistics).
    pub trainable: bool,
}

/// Every parameter of a model, in creation order (which is also the file order).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParamStore {
    /// The parameters.
    pub params: Vec<Param>,
}

impl ParamStore {
    /// Adds a trainable parameter.
    pub fn add(&mut self, name: String, shape: Vec<usize>, data: Vec<f32>) -> ParamId {
        let n = data.len();
        assert_eq!(n, shape.iter().product::<usize>(), "param {name} shape");
        self.params.push(Param {
            name,
            shape,
            data,
            grad: vec![0.0; n],
            trainable: true,
        });
        ParamId(self.params.len() - 1)
    }

    /// Adds a non-trainable buffer (running statistics).
    pub fn add_buffer(&mut self, name: String, data: Vec<f32>) -> ParamId {
        let shape = vec![data.len()];
        self.params.push(Param {
            name,
            shape,
            data,
            grad: Vec::new(),
            trainable: false,
        });
        ParamId(self.params.len() - 1)
    }

    /// Values of a parameter.
    pub fn data(&self, id: ParamId) -> &[f32] {
        &self.params[id.0].data
    }

    /// The parameter itself, mutable.
    pub fn get_mut(&mut self, id: ParamId) -> &mut Param {
        &mut self.params[id.0]
    }

    /// Sets every gradient to zero.
    pub fn zero_grad(&mut self) {
        for p in &mut self.params {
            p.grad.fill(0.0);
        }
    }

    /// Number of trainable scalars.
    pub fn trainable_count(&self) -> usize {
        self.params
            .iter()
            .filter(|p| p.trainable)
            .map(|p| p.data.len())
            .sum()
    }

    /// Finds a parameter by name.
    pub fn find(&self, name: &str) -> Option<&Param> {
        self.params.iter().find(|p| p.name == name)
    }
}

/// Kaiming-uniform values for a weight with `fan_in` inputs: U(-b, b), b = sqrt(6 / fan_in)
/// (suited to tanh/ReLU networks followed by batch norm).
pub fn kaiming_uniform(rng: &mut ChaCha8Rng, len: usize, fan_in: usize) -> Vec<f32> {
    let bound = (6.0 / fan_in.max(1) as f32).sqrt();
    (0..len).map(|_| rng.random_range(-bound..bound)).collect()
}
