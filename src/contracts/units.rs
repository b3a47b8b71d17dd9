//! How physquant writes numbers and texts for people: masses with three significant digits,
//! lengths in centimetres, long texts cut with an ellipsis. The answer text of the geometry
//! backend ("Answer: 0.352 kg") and the labels of the prompt images depend on these.

/// "0.352", "0.0027", "1.96": three significant digits.
pub fn format_kg(kg: f64) -> String {
    if kg <= 0.0 || !kg.is_finite() {
        return format!("{kg}");
    }
    let digits = (2 - kg.log10().floor() as i32).max(0) as usize;
    format!("{kg:.digits$}")
}

/// "8.1 cm", "12 cm", "0.9 cm", "1.20 m".
pub fn length_text(m: f64) -> String {
    let cm = m * 100.0;
    if m >= 1.0 {
        format!("{m:.2} m")
    } else if cm >= 10.0 {
        format!("{cm:.0} cm")
    } else {
        format!("{cm:.1} cm")
    }
}

/// At most `n` characters, with an ellipsis when cut.
pub fn truncate(s: &str, n: usize) -> String {
    if s.chars().count() <= n {
        s.to_owned()
    } else {
        format!("{}…", s.chars().take(n).collect::<String>())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kilograms_print_with_three_significant_digits() {
        assert_eq!(format_kg(0.35214), "0.352");
        assert_eq!(format_kg(0.0026604), "0.00266");
        assert_eq!(format_kg(1.9637), "1.96");
        assert_eq!(format_kg(12.34), "12.3");
    }

    #[test]
    fn lengths_read_naturally() {
        assert_eq!(length_text(0.081), "8.1 cm");
        assert_eq!(length_text(0.125), "12 cm");
        assert_eq!(length_text(0.009), "0.9 cm");
        assert_eq!(length_text(1.2), "1.20 m");
    }
}
