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

/// The first line of clap's message, as `error: ... (see --help)`.
fn one_line(text: &str) -> String {
    let first = text
        .lines()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .unwrap_or("bad command line");
    let first = first.strip_prefix("error: ").unwrap_or(first);
    format!("error: {first} (see --help)")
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
    }
}
