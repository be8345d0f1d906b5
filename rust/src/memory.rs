//! Large arrays on huge pages.
//!
//! Building a contour reference of 10⁶ samples writes ~400 MB of fresh memory;
//! with 4 KiB pages the kernel takes a page fault per page (~10⁵ of them, a
//! quarter of the build's time on the machines measured). Asking for
//! transparent huge pages on the big arrays before they are first written
//! turns that into one fault per 2 MiB. It is advice only: where the kernel
//! does not offer THP (or not on request) nothing changes, and the values
//! are the same either way.

/// Arrays below this size are left alone (a huge page would mostly be waste).
const MIN_BYTES: usize = 4 << 20;
const HUGE: usize = 2 << 20;

/// A vector with room for `n` elements whose whole 2 MiB pages are advised
/// to be huge pages (Linux; elsewhere a plain `Vec::with_capacity`).
pub fn vec_with_capacity<T>(n: usize) -> Vec<T> {
    let v: Vec<T> = Vec::with_capacity(n);
    advise(v.as_ptr() as usize, n.saturating_mul(std::mem::size_of::<T>()));
    v
}

/// `n` copies of `T::default()`, advised like `vec_with_capacity`. Where the
/// default is all zero bits (numbers, arrays of numbers) `vec!` allocates
/// zeroed memory (calloc: fresh pages from the kernel, not written): no
/// sequential fill, and the page faults are taken later by whoever writes the
/// elements first (the parallel passes), where a fill by `resize` writes every
/// page once on one thread before they are written again.
pub fn zeroed<T: Clone + Default>(n: usize) -> Vec<T> {
    let v = vec![T::default(); n];
    advise(v.as_ptr() as usize, n.saturating_mul(std::mem::size_of::<T>()));
    v
}

#[cfg(target_os = "linux")]
fn advise(addr: usize, len: usize) {
    if len < MIN_BYTES {
        return;
    }
    let start = addr.div_ceil(HUGE) * HUGE;
    let end = (addr + len) / HUGE * HUGE;
    if end > start {
        // SAFETY: [start, end) lies inside the allocation just made, which
        // this process owns; MADV_HUGEPAGE changes neither its contents nor
        // its validity (an error, e.g. EINVAL without THP, is ignored).
        unsafe {
            libc::madvise(start as *mut libc::c_void, end - start, libc::MADV_HUGEPAGE);
        }
    }
}

#[cfg(not(target_os = "linux"))]
fn advise(_addr: usize, _len: usize) {}

#[cfg(test)]
mod tests {
    #[test]
    fn advised_vectors_are_ordinary_vectors() {
        let mut v: Vec<f64> = super::vec_with_capacity(1 << 20);
        assert!(v.capacity() >= 1 << 20);
        v.extend((0..1 << 20).map(|i| i as f64));
        assert_eq!(v[12345], 12345.0);
        let w: Vec<u8> = super::vec_with_capacity(10);
        assert!(w.capacity() >= 10);
    }

    #[test]
    fn zeroed_vectors_are_zero() {
        let z: Vec<[f64; 3]> = super::zeroed(1 << 20);
        assert_eq!(z.len(), 1 << 20);
        assert!(z.iter().all(|c| c.iter().all(|v| v.to_bits() == 0)));
        let b: Vec<u8> = super::zeroed(3);
        assert_eq!(b, [0, 0, 0]);
    }
}
