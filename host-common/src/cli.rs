//! The command line of the host binaries.

use std::process::ExitCode;

/// Parses `--starts depots|random` (both host binaries).
pub fn parse_starts(s: &str) -> Result<policy_core::Starts, String> {
    policy_core::Starts::from_name(s)
        .ok_or_else(|| format!("unknown start distribution `{s}` (expected depots or random)"))
}

/// Parses the command line. `--help` and `--version` print and succeed; a missing subcommand
/// prints the help and fails; any other usage error is one line, `error: ... (see --help)`,
/// with exit status 1, as every other error of the binaries.
pub fn parse<C: clap::Parser>() -> Result<C, ExitCode> {
    C::try_parse().map_err(|e| {
        use clap::error::ErrorKind;
        match e.kind() {
            ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => {
                let _ = e.print();
                ExitCode::SUCCESS
            }
            ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => {
                let _ = e.print();
                ExitCode::from(1)
            }
            _ => {
                eprintln!("{}", one_line(&e.to_string()));
                ExitCode::from(1)
            }
        }
    })
}

/// Clap's message in one line, as `error: ... (see --help)`: its first line, then what it
/// lists below it before the usage (the missing arguments, a tip), joined.
fn one_line(text: &str) -> String {
    let mut lines = text
        .lines()
        .map(str::trim)
        .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more information"))
        .filter(|l| !l.is_empty());
    let first = lines.next().unwrap_or("bad command line");
    let first = first.strip_prefix("error: ").unwrap_or(first);
    let rest: Vec<&str> = lines.collect();
    if rest.is_empty() {
        format!("error: {first} (see --help)")
    } else if first.ends_with(':') {
        format!("error: {first} {} (see --help)", rest.join(", "))
    } else {
        format!("error: {first}; {} (see --help)", rest.join("; "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn usage_errors_are_one_line() {
        let text = "error: unexpected argument '--bogus' found\n\nUsage: x eval [OPTIONS]\n\nFor more information, try '--help'.\n";
        assert_eq!(
            one_line(text),
            "error: unexpected argument '--bogus' found (see --help)"
        );
        let text = "error: the following required arguments were not provided:\n  --scenario <SCENARIO>\n  --out <OUT>\n\nUsage: x run --scenario <SCENARIO>\n\nFor more information, try '--help'.\n";
        assert_eq!(
            one_line(text),
            "error: the following required arguments were not provided: --scenario <SCENARIO>, --out <OUT> (see --help)"
        );
        let text = "error: unexpected argument '-1' found\n\n  tip: to pass '-1' as a value, use '-- -1'\n\nUsage: x eval [OPTIONS]\n";
        assert_eq!(
            one_line(text),
            "error: unexpected argument '-1' found; tip: to pass '-1' as a value, use '-- -1' (see --help)"
        );
    }
}
