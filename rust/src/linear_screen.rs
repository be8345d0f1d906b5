//! Linearised screen of axis combinations.
//!
//! The axes are independent dynamic systems; they couple only through the
//! contour error, and for errors of a few µm the signed per-sample error ε(k)
//! of a combination is close to additive in the axes' changes: with ε_b the
//! errors of a base combination b and Δ_{a,c} = ε(b with axis a at c) − ε_b
//! (one evaluation per axis candidate),
//!
//!   ε(x) ≈ ε_b + Σ_a Δ_{a,x_a}.
//!
//! The weighted squared sum of that estimate, S(x) = Σ_k w_k (ε_b + Σ_a Δ)²,
//! is a pairwise function of the choices,
//!
//!   S(x) = Σ w ε_b² + Σ_a U_a(x_a) + Σ_{a<b} P_ab(x_a, x_b),
//!   U_a(c) = Σ w (2 ε_b Δ_{a,c} + Δ_{a,c}²),  P_ab(c, d) = 2 Σ w Δ_{a,c} Δ_{b,d},
//!
//! so a table of Σ L_a + Σ L_a L_b numbers rates every combination of the
//! product; this module returns the best-rated ones. The searches evaluate
//! those exactly and keep an exact improvement only: the screen proposes,
//! the real cost decides. It finds moves where several axes change together
//! (one axis's change cancelling another's in ε_C) that a descent over one or
//! two axes at a time cannot reach, because every partial move is worse.

use std::cmp::Ordering;
use std::collections::BinaryHeap;

use rayon::prelude::*;

/// A rated combination: the estimate S and a position per axis in its label list.
#[derive(Debug, Clone, PartialEq)]
pub struct Rated {
    pub estimate: f64,
    pub pick: Vec<usize>,
}

#[derive(PartialEq)]
struct Entry(f64, Vec<usize>);
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Entry {
    /// Estimate first, then the picks: a total order, so the best `m` are one
    /// set whatever the evaluation order (deterministic on any thread count).
    fn cmp(&self, other: &Self) -> Ordering {
        self.0.total_cmp(&other.0).then_with(|| self.1.cmp(&other.1))
    }
}

fn push_best(heap: &mut BinaryHeap<Entry>, m: usize, e: Entry) {
    if heap.len() < m {
        heap.push(e);
    } else if heap.peek().is_some_and(|top| e < *top) {
        heap.pop();
        heap.push(e);
    }
}

/// The pairwise tables of S for base errors `base`, weights `w` and
/// `deltas[a][c]` (each of the base's length).
pub struct Screen {
    constant: f64,
    unary: Vec<Vec<f64>>,
    /// pair[a][b − a − 1][c · L_b + d] for a < b.
    pair: Vec<Vec<Vec<f64>>>,
    sizes: Vec<usize>,
}

impl Screen {
    pub fn new(base: &[f64], w: &[f64], deltas: &[Vec<Vec<f64>>]) -> Screen {
        let none: Vec<Vec<f64>> = deltas.iter().map(|d| vec![0.0; d.len()]).collect();
        Screen::with_unary(base, w, deltas, &none)
    }

    /// [`Screen::new`] with a known extra term per axis choice (`extra[a][c]`,
    /// e.g. the λ terms of (2.24)) added to the estimate.
    pub fn with_unary(base: &[f64], w: &[f64], deltas: &[Vec<Vec<f64>>], extra: &[Vec<f64>]) -> Screen {
        let na = deltas.len();
        let constant = base.iter().zip(w).map(|(e, w)| w * e * e).sum();
        let unary: Vec<Vec<f64>> = deltas
            .iter()
            .zip(extra)
            .map(|(da, ex)| {
                da.iter()
                    .zip(ex)
                    .map(|(d, x)| {
                        x + d.iter().zip(base).zip(w).map(|((d, e), w)| w * (2.0 * e * d + d * d)).sum::<f64>()
                    })
                    .collect()
            })
            .collect();
        // Weighted copies once, so a pair entry is one dot product.
        let weighted: Vec<Vec<Vec<f64>>> = deltas
            .iter()
            .map(|da| da.iter().map(|d| d.iter().zip(w).map(|(d, w)| 2.0 * w * d).collect()).collect())
            .collect();
        let pair: Vec<Vec<Vec<f64>>> = (0..na)
            .map(|a| {
                (a + 1..na)
                    .map(|b| {
                        let lb = deltas[b].len();
                        (0..deltas[a].len() * lb)
                            .into_par_iter()
                            .map(|cd| {
                                let (c, d) = (cd / lb, cd % lb);
                                weighted[a][c].iter().zip(&deltas[b][d]).map(|(x, y)| x * y).sum()
                            })
                            .collect()
                    })
                    .collect()
            })
            .collect();
        Screen { constant, unary, pair, sizes: deltas.iter().map(|d| d.len()).collect() }
    }

    fn p(&self, a: usize, b: usize, c: usize, d: usize) -> f64 {
        self.pair[a][b - a - 1][c * self.sizes[b] + d]
    }

    /// Estimate S of one combination.
    pub fn estimate(&self, pick: &[usize]) -> f64 {
        let mut s = self.constant;
        for a in 0..pick.len() {
            s += self.unary[a][pick[a]];
            for b in a + 1..pick.len() {
                s += self.p(a, b, pick[a], pick[b]);
            }
        }
        s
    }

    /// Size of the product of the label lists.
    pub fn product(&self) -> Option<u64> {
        self.sizes.iter().try_fold(1u64, |acc, &s| acc.checked_mul(s as u64))
    }

    /// The `m` best-rated combinations of the whole product (ascending S, ties
    /// by the picks), by enumeration: the first axes in parallel, the last one
    /// as a vector per prefix. Cost ≈ product × axes additions.
    pub fn best_of_product(&self, m: usize) -> Vec<Rated> {
        let na = self.sizes.len();
        if na == 0 || m == 0 || self.sizes.contains(&0) {
            return vec![];
        }
        if na == 1 {
            let mut heap = BinaryHeap::new();
            for c in 0..self.sizes[0] {
                push_best(&mut heap, m, Entry(self.constant + self.unary[0][c], vec![c]));
            }
            return finish(heap);
        }
        let last = na - 1;
        let prefix_sizes = &self.sizes[..last];
        let prefixes: u64 = prefix_sizes.iter().map(|&s| s as u64).product();
        let heaps: Vec<BinaryHeap<Entry>> = (0..prefixes)
            .into_par_iter()
            .fold(BinaryHeap::new, |mut heap: BinaryHeap<Entry>, flat| {
                let mut pick = vec![0usize; na];
                let mut f = flat;
                for a in (0..last).rev() {
                    pick[a] = (f % prefix_sizes[a] as u64) as usize;
                    f /= prefix_sizes[a] as u64;
                }
                let mut s = self.constant;
                for a in 0..last {
                    s += self.unary[a][pick[a]];
                    for b in a + 1..last {
                        s += self.p(a, b, pick[a], pick[b]);
                    }
                }
                for c in 0..self.sizes[last] {
                    let mut v = s + self.unary[last][c];
                    for (a, &pa) in pick.iter().enumerate().take(last) {
                        v += self.p(a, last, pa, c);
                    }
                    if heap.len() < m || heap.peek().is_some_and(|top| v <= top.0) {
                        pick[last] = c;
                        push_best(&mut heap, m, Entry(v, pick.clone()));
                    }
                }
                heap
            })
            .collect();
        let mut all = BinaryHeap::new();
        for h in heaps {
            for e in h {
                push_best(&mut all, m, e);
            }
        }
        finish(all)
    }

    /// The `m` best-rated combinations that change exactly the two axes of a
    /// pair (every other axis at its base label `base_pick`), over all pairs.
    pub fn best_pairs(&self, base_pick: &[usize], m: usize) -> Vec<Rated> {
        let na = self.sizes.len();
        let mut heap = BinaryHeap::new();
        for a in 0..na {
            for b in a + 1..na {
                for c in 0..self.sizes[a] {
                    if c == base_pick[a] {
                        continue;
                    }
                    for d in 0..self.sizes[b] {
                        if d == base_pick[b] {
                            continue;
                        }
                        let mut pick = base_pick.to_vec();
                        pick[a] = c;
                        pick[b] = d;
                        push_best(&mut heap, m, Entry(self.estimate(&pick), pick));
                    }
                }
            }
        }
        finish(heap)
    }
}

fn finish(heap: BinaryHeap<Entry>) -> Vec<Rated> {
    heap.into_sorted_vec().into_iter().map(|Entry(estimate, pick)| Rated { estimate, pick }).collect()
}

/// Weights that make S a local model of Σ|ε| instead of Σε² (iteratively
/// reweighted least squares): w_k = 1 / max(|ε_b(k)|, floor), floor a tenth of
/// the mean |ε_b| (so samples near zero error do not dominate).
pub fn l1_weights(base: &[f64]) -> Vec<f64> {
    let mean = base.iter().map(|e| e.abs()).sum::<f64>() / base.len().max(1) as f64;
    let floor = (0.1 * mean).max(f64::MIN_POSITIVE);
    base.iter().map(|e| 1.0 / e.abs().max(floor)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn exact(base: &[f64], w: &[f64], deltas: &[Vec<Vec<f64>>], pick: &[usize]) -> f64 {
        (0..base.len())
            .map(|k| {
                let e = base[k] + pick.iter().enumerate().map(|(a, &c)| deltas[a][c][k]).sum::<f64>();
                w[k] * e * e
            })
            .sum()
    }

    fn problem() -> (Vec<f64>, Vec<f64>, Vec<Vec<Vec<f64>>>) {
        let n = 17;
        let base: Vec<f64> = (0..n).map(|k| ((k * 7 % 5) as f64 - 2.0) * 0.3).collect();
        let w: Vec<f64> = (0..n).map(|k| 1.0 + (k % 3) as f64).collect();
        let deltas: Vec<Vec<Vec<f64>>> = [3usize, 4, 2, 5]
            .iter()
            .enumerate()
            .map(|(a, &l)| {
                (0..l)
                    .map(|c| (0..n).map(|k| (((a + 2) * (c + 1) * (k + 3)) % 11) as f64 * 0.1 - 0.5).collect())
                    .collect()
            })
            .collect();
        (base, w, deltas)
    }

    #[test]
    fn the_pairwise_tables_give_the_squared_sum_and_the_product_ranking_is_exact() {
        let (base, w, deltas) = problem();
        let s = Screen::new(&base, &w, &deltas);
        let mut all: Vec<(f64, Vec<usize>)> = vec![];
        for i in 0..3 {
            for j in 0..4 {
                for l in 0..2 {
                    for q in 0..5 {
                        let p = vec![i, j, l, q];
                        let e = exact(&base, &w, &deltas, &p);
                        assert!((s.estimate(&p) - e).abs() <= 1e-9 * e.abs().max(1.0), "{p:?}");
                        all.push((e, p));
                    }
                }
            }
        }
        all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let best = s.best_of_product(7);
        assert_eq!(best.len(), 7);
        for (r, (e, p)) in best.iter().zip(&all) {
            assert_eq!(&r.pick, p);
            assert!((r.estimate - e).abs() <= 1e-9 * e.abs().max(1.0));
        }
    }

    #[test]
    fn pairs_change_exactly_two_axes() {
        let (base, w, deltas) = problem();
        let s = Screen::new(&base, &w, &deltas);
        let base_pick = vec![0, 1, 0, 2];
        let best = s.best_pairs(&base_pick, 5);
        assert_eq!(best.len(), 5);
        for r in &best {
            assert_eq!(r.pick.iter().zip(&base_pick).filter(|(x, y)| x != y).count(), 2);
        }
        assert!(best.windows(2).all(|p| p[0].estimate <= p[1].estimate));
    }
}
