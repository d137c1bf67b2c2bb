//! `--set KEY=VALUE`: the pair as clap parses it, for the CLI and the examples alike.

/// Splits `KEY=VALUE` at the first `=` (both sides trimmed); clap reports the error with the
/// argument and the value given.
///
/// # Errors
/// Without an `=`, or with an empty key.
pub fn parse_key_value(pair: &str) -> Result<(String, String), String> {
    let (key, value) = pair
        .split_once('=')
        .ok_or_else(|| format!("expected KEY=VALUE, found no '=' in {pair:?}"))?;
    let key = key.trim();
    if key.is_empty() {
        return Err(format!("expected KEY=VALUE, found no key in {pair:?}"));
    }
    Ok((key.to_owned(), value.trim().to_owned()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splits_at_the_first_equals_sign() {
        assert_eq!(
            parse_key_value(" solver = jacobi=x "),
            Ok(("solver".to_owned(), "jacobi=x".to_owned()))
        );
        assert!(
            parse_key_value("area_samples")
                .unwrap_err()
                .contains("area_samples")
        );
        assert!(parse_key_value("=3").is_err());
    }
}
