//! Eight doubles evaluated together (`L`), and points of eight (`P`, structure
//! of arrays), for the batch kernel of groups of eight candidates (`batch_group`).
//!
//! Every operation is the scalar IEEE operation applied lane by lane: no fused
//! multiply-add and no reassociation, so a lane's value is bit for bit the
//! value the scalar expression of the same shape gives (`tool::dot` is
//! `(a0·b0 + a1·b1) + a2·b2`, and so is `dot_pp` here).
//!
//! On x86-64 `L` is two AVX registers and its methods are AVX instructions
//! (written with intrinsics: left to itself the compiler vectorised this code
//! at 128 bits only). Eight lanes rather than four: the trackers' scalar
//! control (segment indices, bounds, decisions) is shared by twice as many
//! candidates, and each operation is two independent instructions whose
//! latencies overlap (measured: 168 instead of 214 instructions per batch
//! point, batch/`step_cc` loop ratio 4.0 instead of 3.05); more registers
//! than the 16 of AVX2 would spill. They may run only where AVX2 was
//! detected: the one caller is the AVX2 kernel of `batch_group` (and its test,
//! which checks first). Elsewhere `L` is an array of eight doubles.

use crate::tool::V3;

#[cfg(target_arch = "x86_64")]
mod imp {
    use std::arch::x86_64::*;

    /// Eight doubles in two AVX registers (two independent chains per
    /// operation: the latencies of one half overlap with the other's).
    #[derive(Debug, Clone, Copy)]
    pub struct L([__m256d; 2]);

    /// A decision per lane (all-ones or all-zeros lanes).
    #[derive(Debug, Clone, Copy)]
    pub struct M([__m256d; 2]);

    macro_rules! halves {
        ($ty:ident, |$h:ident| $e:expr) => {
            // SAFETY: see the module docs
            $ty([0, 1].map(|$h| unsafe { $e }))
        };
    }

    // SAFETY (every `unsafe` block below): AVX instructions on registers and
    // on local arrays of doubles; the module docs say where they may run.
    impl L {
        #[inline(always)]
        pub fn splat(v: f64) -> L {
            let x = unsafe { _mm256_set1_pd(v) };
            L([x, x])
        }
        #[inline(always)]
        pub fn from_array(a: [f64; 8]) -> L {
            halves!(L, |h| _mm256_loadu_pd(a.as_ptr().add(4 * h)))
        }
        #[inline(always)]
        pub fn to_array(self) -> [f64; 8] {
            let mut a = [0.0; 8];
            unsafe {
                _mm256_storeu_pd(a.as_mut_ptr(), self.0[0]);
                _mm256_storeu_pd(a.as_mut_ptr().add(4), self.0[1]);
            }
            a
        }
        #[inline(always)]
        pub fn sqrt(self) -> L {
            halves!(L, |h| _mm256_sqrt_pd(self.0[h]))
        }
        /// `f64::clamp` lane by lane (NaN stays NaN).
        #[inline(always)]
        pub fn clamp(self, lo: f64, hi: f64) -> L {
            let (lo, hi) = (L::splat(lo), L::splat(hi));
            let x = self.select(self.lt(lo), lo);
            x.select(x.gt(hi), hi)
        }
        #[inline(always)]
        pub fn lt(self, b: L) -> M {
            halves!(M, |h| _mm256_cmp_pd::<_CMP_LT_OQ>(self.0[h], b.0[h]))
        }
        #[inline(always)]
        pub fn le(self, b: L) -> M {
            halves!(M, |h| _mm256_cmp_pd::<_CMP_LE_OQ>(self.0[h], b.0[h]))
        }
        #[inline(always)]
        pub fn gt(self, b: L) -> M {
            halves!(M, |h| _mm256_cmp_pd::<_CMP_GT_OQ>(self.0[h], b.0[h]))
        }
        /// `self >= 1` lane by lane.
        #[inline(always)]
        pub fn ge_one(self) -> M {
            halves!(M, |h| _mm256_cmp_pd::<_CMP_GE_OQ>(self.0[h], _mm256_set1_pd(1.0)))
        }
        /// `f64::is_finite` lane by lane: |x| < ∞ (false for NaN).
        #[inline(always)]
        pub fn is_finite(self) -> M {
            halves!(M, |h| _mm256_cmp_pd::<_CMP_LT_OQ>(
                _mm256_andnot_pd(_mm256_set1_pd(-0.0), self.0[h]),
                _mm256_set1_pd(f64::INFINITY)
            ))
        }
        /// `if m { a } else { self }` lane by lane.
        #[inline(always)]
        pub fn select(self, m: M, a: L) -> L {
            halves!(L, |h| _mm256_blendv_pd(self.0[h], a.0[h], m.0[h]))
        }
    }

    /// Four rows (C_L, u) as points of four: two loads per row and a
    /// transposition in registers.
    #[inline(always)]
    unsafe fn rows4(r: &[&[f64; 6]]) -> ([__m256d; 3], [__m256d; 3]) {
        let a: [__m256d; 4] = std::array::from_fn(|l| _mm256_loadu_pd(r[l].as_ptr()));
        let b: [__m128d; 4] = std::array::from_fn(|l| _mm_loadu_pd(r[l].as_ptr().add(4)));
        // x0 x1 z0 z1 | y0 y1 ux0 ux1 | x2 x3 z2 z3 | y2 y3 ux2 ux3
        let (t0, t1) = (_mm256_unpacklo_pd(a[0], a[1]), _mm256_unpackhi_pd(a[0], a[1]));
        let (t2, t3) = (_mm256_unpacklo_pd(a[2], a[3]), _mm256_unpackhi_pd(a[2], a[3]));
        // uy0 uz0 uy2 uz2 | uy1 uz1 uy3 uz3
        let b02 = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(b[0]), b[2]);
        let b13 = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(b[1]), b[3]);
        (
            [
                _mm256_permute2f128_pd::<0x20>(t0, t2),
                _mm256_permute2f128_pd::<0x20>(t1, t3),
                _mm256_permute2f128_pd::<0x31>(t0, t2),
            ],
            [_mm256_permute2f128_pd::<0x31>(t1, t3), _mm256_unpacklo_pd(b02, b13), _mm256_unpackhi_pd(b02, b13)],
        )
    }

    /// The tool positions of eight candidate rows (C_L, u) as points of eight.
    #[inline(always)]
    pub fn rows(r: [&[f64; 6]; 8]) -> ([L; 3], [L; 3]) {
        // SAFETY: see the module docs
        let ((c0, u0), (c1, u1)) = unsafe { (rows4(&r[..4]), rows4(&r[4..])) };
        (std::array::from_fn(|c| L([c0[c], c1[c]])), std::array::from_fn(|c| L([u0[c], u1[c]])))
    }

    macro_rules! op {
        ($tr:ident, $f:ident, $intr:ident) => {
            impl std::ops::$tr for L {
                type Output = L;
                #[inline(always)]
                fn $f(self, b: L) -> L {
                    halves!(L, |h| $intr(self.0[h], b.0[h]))
                }
            }
        };
    }
    op!(Add, add, _mm256_add_pd);
    op!(Sub, sub, _mm256_sub_pd);
    op!(Mul, mul, _mm256_mul_pd);
    op!(Div, div, _mm256_div_pd);

    impl std::ops::Neg for L {
        type Output = L;
        /// The sign bit flipped, as scalar `-x`.
        #[inline(always)]
        fn neg(self) -> L {
            halves!(L, |h| _mm256_xor_pd(self.0[h], _mm256_set1_pd(-0.0)))
        }
    }

    impl M {
        #[inline(always)]
        fn bits(self) -> i32 {
            unsafe { _mm256_movemask_pd(self.0[0]) | (_mm256_movemask_pd(self.0[1]) << 4) }
        }
        #[inline(always)]
        pub fn and(self, b: M) -> M {
            halves!(M, |h| _mm256_and_pd(self.0[h], b.0[h]))
        }
        #[inline(always)]
        pub fn all(self) -> bool {
            self.bits() == 0xff
        }
        /// The common value of the eight decisions, `None` when they differ.
        #[inline(always)]
        pub fn uniform(self) -> Option<bool> {
            match self.bits() {
                0 => Some(false),
                0xff => Some(true),
                _ => None,
            }
        }
    }
}

#[cfg(not(target_arch = "x86_64"))]
mod imp {
    /// Eight doubles (the compiler vectorises what it can).
    #[derive(Debug, Clone, Copy)]
    pub struct L([f64; 8]);

    /// A decision per lane.
    #[derive(Debug, Clone, Copy)]
    pub struct M([bool; 8]);

    #[inline(always)]
    fn zip(a: L, b: L, f: impl Fn(f64, f64) -> f64) -> L {
        L(std::array::from_fn(|i| f(a.0[i], b.0[i])))
    }

    impl L {
        #[inline(always)]
        pub fn splat(v: f64) -> L {
            L([v; 8])
        }
        #[inline(always)]
        pub fn from_array(a: [f64; 8]) -> L {
            L(a)
        }
        #[inline(always)]
        pub fn to_array(self) -> [f64; 8] {
            self.0
        }
        #[inline(always)]
        pub fn sqrt(self) -> L {
            L(self.0.map(f64::sqrt))
        }
        #[inline(always)]
        pub fn clamp(self, lo: f64, hi: f64) -> L {
            L(self.0.map(|x| x.clamp(lo, hi)))
        }
        #[inline(always)]
        pub fn lt(self, b: L) -> M {
            M(std::array::from_fn(|i| self.0[i] < b.0[i]))
        }
        #[inline(always)]
        pub fn le(self, b: L) -> M {
            M(std::array::from_fn(|i| self.0[i] <= b.0[i]))
        }
        #[inline(always)]
        pub fn gt(self, b: L) -> M {
            M(std::array::from_fn(|i| self.0[i] > b.0[i]))
        }
        #[inline(always)]
        pub fn ge_one(self) -> M {
            M(std::array::from_fn(|i| self.0[i] >= 1.0))
        }
        #[inline(always)]
        pub fn is_finite(self) -> M {
            M(std::array::from_fn(|i| self.0[i].is_finite()))
        }
        #[inline(always)]
        pub fn select(self, m: M, a: L) -> L {
            L(std::array::from_fn(|i| if m.0[i] { a.0[i] } else { self.0[i] }))
        }
    }

    /// The tool positions of eight candidate rows (C_L, u) as points of eight.
    #[inline(always)]
    pub fn rows(r: [&[f64; 6]; 8]) -> ([L; 3], [L; 3]) {
        let col = |c: usize| L(std::array::from_fn(|l| r[l][c]));
        ([col(0), col(1), col(2)], [col(3), col(4), col(5)])
    }

    macro_rules! op {
        ($tr:ident, $f:ident, $o:tt) => {
            impl std::ops::$tr for L {
                type Output = L;
                #[inline(always)]
                fn $f(self, b: L) -> L {
                    zip(self, b, |x, y| x $o y)
                }
            }
        };
    }
    op!(Add, add, +);
    op!(Sub, sub, -);
    op!(Mul, mul, *);
    op!(Div, div, /);

    impl std::ops::Neg for L {
        type Output = L;
        #[inline(always)]
        fn neg(self) -> L {
            L(self.0.map(|x| -x))
        }
    }

    impl M {
        #[inline(always)]
        pub fn and(self, b: M) -> M {
            M(std::array::from_fn(|i| self.0[i] & b.0[i]))
        }
        #[inline(always)]
        pub fn all(self) -> bool {
            self.0.iter().all(|&b| b)
        }
        #[inline(always)]
        pub fn uniform(self) -> Option<bool> {
            if self.0.iter().all(|&b| b == self.0[0]) {
                Some(self.0[0])
            } else {
                None
            }
        }
    }
}

pub(super) use imp::{rows, L, M};

pub(super) const N: usize = 8;

/// A point per lane: x, y, z of the lanes.
pub(super) type P = [L; 3];

#[inline(always)]
pub(super) fn splat(v: f64) -> L {
    L::splat(v)
}

#[inline(always)]
pub(super) fn and(a: M, b: M) -> M {
    a.and(b)
}

#[inline(always)]
pub(super) fn all(m: M) -> bool {
    m.all()
}

/// The common value of the lanes' decisions, `None` when they differ.
#[inline(always)]
pub(super) fn uniform(m: M) -> Option<bool> {
    m.uniform()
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

/// The lanes of a point, one `V3` each (for tests).
#[cfg(test)]
#[inline(always)]
pub(super) fn lanes(p: &P) -> [V3; N] {
    let (x, y, z) = (p[0].to_array(), p[1].to_array(), p[2].to_array());
    std::array::from_fn(|i| [x[i], y[i], z[i]])
}
