//! Finite-difference checks of every layer's backward pass (the training code is
//! hand-written, so these are what stands between a sign error and a model that silently
//! does not learn). Each check perturbs inputs and parameters of `L = sum r_i y_i` (fixed
//! random `r`) by +-eps and compares the centred difference with the analytic gradient.
//! Binary layers are checked through the parts that have a derivative (the XNOR scale)
//! plus the straight-through rule.
//!
//! - [`common`]: the finite-difference comparison and its helpers;
//! - [`layers`]: each layer alone, entry by entry;
//! - [`models`]: whole models end to end, statistically where ReLU kinks are straddled.

mod common;
mod layers;
mod models;
