//! Nonlinear multi-rate axis drive model.
