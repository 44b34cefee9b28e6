//! Number lists as they are typed on the command line (and printed by Slurm): `3`,
//! `1-10`, `3,17,200-210`. One parser for seed lists, recorded episodes and array tasks.

use std::collections::BTreeSet;

/// The numbers of `spec`: comma-separated numbers and inclusive `a-b` ranges, each number
/// read (and checked) by `item`; a range that runs backwards or a list of more than `max`
/// numbers is an error.
pub fn parse(
    spec: &str,
    item: impl Fn(&str) -> Result<u64, String>,
    max: u64,
) -> Result<BTreeSet<u64>, String> {
    let mut set = BTreeSet::new();
    for part in spec.split(',') {
        match part.split_once('-') {
            Some((a, b)) => {
                let (a, b) = (item(a)?, item(b)?);
                if a > b {
                    return Err(format!("range {a}-{b} runs backwards"));
                }
                if b - a >= max || set.len() as u64 + (b - a + 1) > max {
                    return Err(format!("more than {max} numbers"));
                }
                set.extend(a..=b);
            }
            None => {
                set.insert(item(part)?);
            }
        }
        if set.len() as u64 > max {
            return Err(format!("more than {max} numbers"));
        }
    }
    Ok(set)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn num(p: &str) -> Result<u64, String> {
        p.trim()
            .parse()
            .map_err(|_| format!("`{p}` is not a number"))
    }

    #[test]
    fn lists_and_ranges() {
        let got = |s: &str| parse(s, num, 100).map(|v| v.into_iter().collect::<Vec<_>>());
        assert_eq!(got("0-3"), Ok(vec![0, 1, 2, 3]));
        assert_eq!(got("7, 1-2,2"), Ok(vec![1, 2, 7]));
        assert_eq!(got("1,4-5,9"), Ok(vec![1, 4, 5, 9]));
        assert_eq!(got("3-1").unwrap_err(), "range 3-1 runs backwards");
        assert_eq!(got("0-100").unwrap_err(), "more than 100 numbers");
        assert!(got("").is_err() && got("1-").is_err() && got("a").is_err());
    }
}
