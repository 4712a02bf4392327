//! Numbers as SVG and G-code want them: at most 3 decimals, no trailing zeros, never `-0`.

/// `v` with at most 3 decimals, trailing zeros dropped, `-0` written as `0`.
pub fn fixed3(v: f64) -> String {
    let s = format!("{:.3}", v);
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" || s.is_empty() {
        "0".into()
    } else {
        s.to_string()
    }
}
