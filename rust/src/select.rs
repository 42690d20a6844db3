//! Branch-free choices for the lane forms of the plant, the fractional
//! operators and the controllers.
//!
//! A lane form runs the same operation on several independent inputs side by
//! side; a branch per lane would stop the compiler from packing the lanes into
//! vector registers, a bitwise select does not. Both give the same value, bit
//! for bit (NaNs and signed zeros included).

/// All ones when `b`, else zero: a mask for [`select`].
#[inline(always)]
pub fn mask(b: bool) -> u64 {
    (b as u64).wrapping_neg()
}

/// `a` where `m` is all ones, `b` where it is zero.
#[inline(always)]
pub fn select(m: u64, a: f64, b: f64) -> f64 {
    f64::from_bits((a.to_bits() & m) | (b.to_bits() & !m))
}

/// [`select`] when `branch_free`, a branch otherwise: the same value either
/// way. Selects suit loops over many lanes (throughput-bound, they
/// vectorise); branches suit a single candidate's loop (latency-bound, and
/// its conditions are predictable, so a branch adds no latency where a select
/// does). `branch_free` is a constant wherever this is inlined.
#[inline(always)]
pub fn choose(branch_free: bool, m: u64, a: f64, b: f64) -> f64 {
    if branch_free {
        select(m, a, b)
    } else if m != 0 {
        a
    } else {
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn select_keeps_every_bit() {
        for (a, b) in [
            (1.5, -2.0),
            (f64::NAN, 0.0),
            (-0.0, 0.0),
            (f64::INFINITY, 3.0),
        ] {
            for bf in [false, true] {
                assert_eq!(choose(bf, mask(true), a, b).to_bits(), a.to_bits());
                assert_eq!(choose(bf, mask(false), a, b).to_bits(), b.to_bits());
            }
        }
    }
}
