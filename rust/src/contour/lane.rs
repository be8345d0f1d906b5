//! Four doubles evaluated together (`L`), and points of four (`P`, structure
//! of arrays), for the batch kernel of four candidates (`lanes`).
//!
//! Every operation is the scalar IEEE operation applied lane by lane, written
//! over contiguous arrays so that the compiler emits one vector instruction
//! for the four lanes (two with baseline SSE2, one with AVX2). No fused
//! multiply-add and no reassociation: a lane's value is bit for bit the value
//! the scalar expression of the same shape gives (`tool::dot` is
//! `(a0·b0 + a1·b1) + a2·b2`, and so is `dot_pv` here).

use crate::tool::V3;

pub(super) const N: usize = 4;

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct L(pub [f64; N]);

/// A point per lane: x, y, z of the four lanes.
pub(super) type P = [L; 3];

/// A decision per lane.
pub(super) type M = [bool; N];

#[inline(always)]
pub(super) fn splat(v: f64) -> L {
    L([v; N])
}

#[inline(always)]
fn zip(a: L, b: L, f: impl Fn(f64, f64) -> f64) -> L {
    L(std::array::from_fn(|i| f(a.0[i], b.0[i])))
}

impl std::ops::Add for L {
    type Output = L;
    #[inline(always)]
    fn add(self, b: L) -> L {
        zip(self, b, |x, y| x + y)
    }
}
impl std::ops::Sub for L {
    type Output = L;
    #[inline(always)]
    fn sub(self, b: L) -> L {
        zip(self, b, |x, y| x - y)
    }
}
impl std::ops::Mul for L {
    type Output = L;
    #[inline(always)]
    fn mul(self, b: L) -> L {
        zip(self, b, |x, y| x * y)
    }
}
impl std::ops::Div for L {
    type Output = L;
    #[inline(always)]
    fn div(self, b: L) -> L {
        zip(self, b, |x, y| x / y)
    }
}
impl std::ops::Neg for L {
    type Output = L;
    #[inline(always)]
    fn neg(self) -> L {
        L(self.0.map(|x| -x))
    }
}

impl L {
    #[inline(always)]
    pub(super) fn sqrt(self) -> L {
        L(self.0.map(f64::sqrt))
    }
    /// `f64::clamp` lane by lane (same NaN behaviour).
    #[inline(always)]
    pub(super) fn clamp(self, lo: f64, hi: f64) -> L {
        L(self.0.map(|x| x.clamp(lo, hi)))
    }
    #[inline(always)]
    pub(super) fn lt(self, b: L) -> M {
        std::array::from_fn(|i| self.0[i] < b.0[i])
    }
    #[inline(always)]
    pub(super) fn le(self, b: L) -> M {
        std::array::from_fn(|i| self.0[i] <= b.0[i])
    }
    #[inline(always)]
    pub(super) fn gt(self, b: L) -> M {
        std::array::from_fn(|i| self.0[i] > b.0[i])
    }
    /// `self >= 1` lane by lane.
    #[inline(always)]
    pub(super) fn ge_one(self) -> M {
        std::array::from_fn(|i| self.0[i] >= 1.0)
    }
    #[inline(always)]
    pub(super) fn is_finite(self) -> M {
        std::array::from_fn(|i| self.0[i].is_finite())
    }
    /// `if m { a } else { self }` lane by lane.
    #[inline(always)]
    pub(super) fn select(self, m: M, a: L) -> L {
        L(std::array::from_fn(|i| if m[i] { a.0[i] } else { self.0[i] }))
    }
}

#[inline(always)]
pub(super) fn and(a: M, b: M) -> M {
    std::array::from_fn(|i| a[i] & b[i])
}

#[inline(always)]
pub(super) fn all(m: M) -> bool {
    m[0] & m[1] & m[2] & m[3]
}

/// The common value of four decisions, `None` when they differ.
#[inline(always)]
pub(super) fn uniform(m: M) -> Option<bool> {
    if m[1] == m[0] && m[2] == m[0] && m[3] == m[0] {
        Some(m[0])
    } else {
        None
    }
}

#[inline(always)]
pub(super) fn splat3(v: V3) -> P {
    [splat(v[0]), splat(v[1]), splat(v[2])]
}

/// `tool::sub` of points.
#[inline(always)]
pub(super) fn sub_pp(a: P, b: P) -> P {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `tool::add` of points.
#[inline(always)]
pub(super) fn add_pp(a: P, b: P) -> P {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// `tool::dot` of points.
#[inline(always)]
pub(super) fn dot_pp(a: P, b: P) -> L {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `tool::axpy(a, s, b)` = a + s·b of points.
#[inline(always)]
pub(super) fn axpy_p(a: P, s: L, b: P) -> P {
    [a[0] + s * b[0], a[1] + s * b[1], a[2] + s * b[2]]
}

/// `tool::scale` of a point.
#[inline(always)]
pub(super) fn scale_p(a: P, s: L) -> P {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// `select` of points.
#[inline(always)]
pub(super) fn select_p(a: P, m: M, b: P) -> P {
    [a[0].select(m, b[0]), a[1].select(m, b[1]), a[2].select(m, b[2])]
}

/// Lane `i` of a point.
#[inline(always)]
pub(super) fn lane(p: &P, i: usize) -> V3 {
    [p[0].0[i], p[1].0[i], p[2].0[i]]
}
