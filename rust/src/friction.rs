//! Friction as the drive model sees it: the law (A.9) of thesis App. A with
//! the parameters of Table A.1, in two variants, and the friction
//! compensation a CNC adds at reversals.
//!
//! (A.9): i_fr = a·e^{bV} + c·e^{dV} for V > 0, its odd continuation
//! −a·e^{−bV} − c·e^{−dV} for V < 0, and i_fr ∈ [−i_0, i_0] at V = 0
//! (V in m/min, rev/min for rotary axes). Table A.1 has i_0 = a + c to the
//! printed digits on every axis: the breakaway level is the law's own value at
//! V = 0±, not a separate static-friction peak.
//!
//! * [`FrictionLaw::Stiction`]: (A.9) with a stick state. At V = 0 the axis
//!   stays still while the drive current |i − i_g| ≤ i_0, and the speed is set
//!   to zero when it would cross zero within a current-loop step.
//! * [`FrictionLaw::Regularised`]: (A.9) without a stick state. Inside a band
//!   |V| < V_b the friction current is the straight line through the origin
//!   that meets (A.9) at ±V_b; outside the band it is (A.9). This is how a
//!   fixed-step block-diagram implementation of (A.9) (a static map of V fed
//!   back into J dΩ/dt, thesis Fig A.4 and the Simulink model of Fig 4.24)
//!   behaves: the set-valued branch at V = 0 has no block, and the speed
//!   chatters through zero within about one solver step's velocity change
//!   (T_c·K_t·i_0/J, 0.0035 m/min on Y), so the map acts as a steep line of
//!   that width. The band is integrated implicitly (the steep line is stiff).
//!
//! Friction compensation (a CNC feature the thesis assumes, Introduction: "the
//! feed forward friction compensation is well designed in CNC"): at each sign
//! change of the setpoint velocity the drive's current reference receives a
//! pulse a_fc·e^{−t/t_fc} in the new direction, optionally scaled with the
//! setpoint acceleration at the reversal (the amplitude characteristic of
//! Siemens' friction compensation: full amplitude from `accel_ref` on,
//! proportionally less below).

use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::errors::{OgaError, Result};

/// Which friction law an axis drive uses (machine file `axes.<X>.friction.law`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FrictionLaw {
    /// (A.9) with a stick state at V = 0.
    #[default]
    Stiction,
    /// (A.9) without a stick state, a straight line through the band |V| < V_b.
    Regularised,
}

impl FrictionLaw {
    pub const ALL: [FrictionLaw; 2] = [FrictionLaw::Stiction, FrictionLaw::Regularised];

    pub fn as_str(self) -> &'static str {
        match self {
            FrictionLaw::Stiction => "stiction",
            FrictionLaw::Regularised => "regularised",
        }
    }
}

impl FromStr for FrictionLaw {
    type Err = OgaError;
    fn from_str(s: &str) -> Result<FrictionLaw> {
        FrictionLaw::ALL.into_iter().find(|l| l.as_str() == s).ok_or_else(|| {
            OgaError::input("friction law", format!("unknown law {s:?} (expected \"stiction\" or \"regularised\")"))
        })
    }
}

/// The friction set-ups a machine can be switched to as a whole
/// ([`crate::machine::Machine::with_friction_variant`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrictionVariant {
    /// (A.9) with stiction, no compensation: the bundled thesis reproduction.
    Stiction,
    /// (A.9) with stiction and the machine file's friction compensation on.
    Compensated,
    /// Regularised (A.9), no compensation.
    Regularised,
}

impl FrictionVariant {
    pub const ALL: [FrictionVariant; 3] =
        [FrictionVariant::Stiction, FrictionVariant::Compensated, FrictionVariant::Regularised];

    pub fn as_str(self) -> &'static str {
        match self {
            FrictionVariant::Stiction => "stiction",
            FrictionVariant::Compensated => "compensated",
            FrictionVariant::Regularised => "regularised",
        }
    }
}

impl FromStr for FrictionVariant {
    type Err = OgaError;
    fn from_str(s: &str) -> Result<FrictionVariant> {
        FrictionVariant::ALL.into_iter().find(|v| v.as_str() == s).ok_or_else(|| {
            OgaError::input(
                "friction variant",
                format!("unknown variant {s:?} (expected \"stiction\", \"compensated\" or \"regularised\")"),
            )
        })
    }
}

/// Sliding branch of (A.9) and its odd continuation: the friction current (A)
/// at velocity `v` (m/min or rev/min) of a moving axis, parameters [a, b, c, d].
#[inline]
pub fn sliding_current(p: &[f64; 4], v: f64) -> f64 {
    let [a, b, c, d] = *p;
    if v >= 0.0 {
        a * (b * v).exp() + c * (d * v).exp()
    } else {
        -a * (-b * v).exp() - c * (-d * v).exp()
    }
}

/// Regularised (A.9) at velocity `v` with band half-width `band` (same unit):
/// the line through the origin and (±band, ±(A.9)(band)) inside, (A.9) outside.
#[inline]
pub fn regularised_current(p: &[f64; 4], band: f64, v: f64) -> f64 {
    if v.abs() < band {
        sliding_current(p, band) * (v / band)
    } else {
        sliding_current(p, v)
    }
}

/// Amplitude factor of the compensation pulse for a setpoint acceleration of
/// magnitude `acc` at the reversal: 1 when `accel_ref` is 0 (constant
/// amplitude), else min(acc/accel_ref, 1).
#[inline]
pub fn compensation_scale(acc: f64, accel_ref: f64) -> f64 {
    if accel_ref > 0.0 {
        (acc.abs() / accel_ref).min(1.0)
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const Y: [f64; 4] = [1.253, 0.01895, -0.3629, -0.4026];

    #[test]
    fn regularised_equals_a9_outside_its_band_and_is_continuous_at_its_edge() {
        // Outside |V| < V_b the regularised law is (A.9) bit for bit; at the
        // edge the line meets (A.9); inside it is odd and monotone.
        let band = 0.01;
        for v in [0.01, 0.0100001, 0.05, 0.3, 1.0, 3.0, 15.0, 30.0] {
            for s in [1.0, -1.0] {
                assert_eq!(regularised_current(&Y, band, s * v).to_bits(), sliding_current(&Y, s * v).to_bits(), "{v}");
            }
        }
        let inside = regularised_current(&Y, band, band * (1.0 - 1e-12));
        assert!((inside - sliding_current(&Y, band)).abs() < 1e-9);
        let mut last = f64::NEG_INFINITY;
        for k in -100..=100 {
            let v = band * k as f64 / 101.0;
            let i = regularised_current(&Y, band, v);
            assert_eq!(i.to_bits(), (-regularised_current(&Y, band, -v)).to_bits());
            assert!(i > last);
            last = i;
        }
        assert_eq!(regularised_current(&Y, band, 0.0), 0.0);
    }

    #[test]
    fn option_names_round_trip_and_bad_names_are_named() {
        for l in FrictionLaw::ALL {
            assert_eq!(l.as_str().parse::<FrictionLaw>().unwrap(), l);
        }
        for v in FrictionVariant::ALL {
            assert_eq!(v.as_str().parse::<FrictionVariant>().unwrap(), v);
        }
        let e = "coulomb".parse::<FrictionLaw>().unwrap_err().to_string();
        assert!(e.contains("coulomb") && e.contains("regularised"), "{e}");
        let e = "on".parse::<FrictionVariant>().unwrap_err().to_string();
        assert!(e.contains("compensated"), "{e}");
    }

    #[test]
    fn compensation_amplitude_characteristic() {
        assert_eq!(compensation_scale(0.3, 0.0), 1.0);
        assert_eq!(compensation_scale(-0.5, 1.0), 0.5);
        assert_eq!(compensation_scale(3.0, 1.0), 1.0);
    }
}
