//! A statement's comma-separated values when every one is a plain decimal
//! number: the readers' fast path for the records posts write by the
//! thousand (APT `CIRCLE/`).
//!
//! A plain number is `[+-]digits[.digits][(e|E)[+-]digits]` (digits on at
//! least one side of the point), with blanks around it, and at most
//! `max_abs` in magnitude. Anything else (an empty field, `inf`, `nan`, a
//! digit separator `_`, a Fortran `D` exponent, a word) makes the whole
//! list `None`: the reader then takes its checked path, which names the
//! value that is wrong. Rust's `str::parse::<f64>` and Python's `float`
//! both round a decimal string correctly, so the values are the same bits.

/// The values of `text` split at commas, or `None` when one is not plain
/// or its magnitude exceeds `max_abs`.
pub fn plain_numbers(text: &str, max_abs: f64) -> Option<Vec<f64>> {
    let mut values = Vec::with_capacity(12);
    for field in text.split(',') {
        let token = field.trim_matches(|c: char| c == ' ' || c == '\t');
        if !is_plain(token.as_bytes()) {
            return None;
        }
        let v: f64 = token.parse().ok()?;
        // never NaN (the grammar has no `nan`); an overflow such as 1e400 is inf
        if v.abs() > max_abs {
            return None;
        }
        values.push(v);
    }
    Some(values)
}

/// `[+-]digits[.digits][(e|E)[+-]digits]` with digits before or after the point.
fn is_plain(s: &[u8]) -> bool {
    let mut i = 0;
    if i < s.len() && (s[i] == b'+' || s[i] == b'-') {
        i += 1;
    }
    let int_start = i;
    while i < s.len() && s[i].is_ascii_digit() {
        i += 1;
    }
    let mut digits = i - int_start;
    if i < s.len() && s[i] == b'.' {
        i += 1;
        let frac_start = i;
        while i < s.len() && s[i].is_ascii_digit() {
            i += 1;
        }
        digits += i - frac_start;
    }
    if digits == 0 {
        return false;
    }
    if i < s.len() && (s[i] == b'e' || s[i] == b'E') {
        i += 1;
        if i < s.len() && (s[i] == b'+' || s[i] == b'-') {
            i += 1;
        }
        let exp_start = i;
        while i < s.len() && s[i].is_ascii_digit() {
            i += 1;
        }
        if i == exp_start {
            return false;
        }
    }
    i == s.len()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_records_are_read_as_written() {
        assert_eq!(plain_numbers(" 1.5, -2 ,+.25,3.,1e3,2E-2", 1e9), Some(vec![1.5, -2.0, 0.25, 3.0, 1000.0, 0.02]));
        assert_eq!(plain_numbers("0.1", 1e9).map(|v| v[0].to_bits()), Some(0.1f64.to_bits()));
    }

    #[test]
    fn anything_not_plain_sends_the_record_the_checked_way() {
        for text in ["", "1,,2", "inf", "nan", "1_0", "1.0D0", "1e", ".", "-", "1.2.3", "X1", "1 2", "1e10", "1e400"] {
            assert_eq!(plain_numbers(text, 1e9), None, "{text:?}");
        }
    }
}
