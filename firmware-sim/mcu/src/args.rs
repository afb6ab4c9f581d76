//! Mission settings from the semihosting command line: `key=value` words after the first
//! (the image's file name), e.g. `qemu-system-arm ... -kernel IMAGE -append "policy=ga slots=500"`.
//!
//! | key | values | default |
//! |---|---|---|
//! | `policy` | `tour`, `ga`, `nn`, `rw`, `dqn` (the embedded model blob) | `tour` (`dqn` without the `baselines` feature) |
//! | `slots` | mission length `T`, >= 1 | 2000 |
//! | `seed` | base seed (the mission is test episode 0 of it from the depots: `episode_seed(Stream::Test, seed, 0)`) | 1 |
//! | `lambda` | power weight, a whole number | 25 |
//! | `trace` | `1`: one line per decision, `0`: digest only | 1 |
//! | `link` | `uart`: fly UAV `uav` as its flight controller behind USART1 (feature `uart-link`) instead of the whole mission | off |
//! | `uav` | with `link=uart`: the UAV index, below 8 | 0 |

#[cfg(feature = "baselines")]
use firmware_sim::baseline::BaselineKind;

/// Which policy flies the mission.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PolicyChoice {
    /// A baseline of `firmware_sim::baseline`.
    #[cfg(feature = "baselines")]
    Baseline(BaselineKind),
    /// The Q-network of the embedded model blob (`policy_core::policy::QNetPolicy`).
    Dqn,
}

impl PolicyChoice {
    /// The choice named `name` (`tour`, `ga`, `nn`, `rw`, `dqn`).
    pub fn from_name(name: &str) -> Option<PolicyChoice> {
        if name == "dqn" {
            return Some(PolicyChoice::Dqn);
        }
        #[cfg(feature = "baselines")]
        if let Some(kind) = BaselineKind::from_name(name) {
            return Some(PolicyChoice::Baseline(kind));
        }
        None
    }

    /// The name `from_name` takes.
    pub const fn name(self) -> &'static str {
        match self {
            #[cfg(feature = "baselines")]
            PolicyChoice::Baseline(kind) => kind.name(),
            PolicyChoice::Dqn => "dqn",
        }
    }
}

/// What to fly.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Settings {
    /// The policy.
    pub policy: PolicyChoice,
    /// Mission length in slots.
    pub slots: u32,
    /// Base seed.
    pub seed: u64,
    /// Power weight `lambda` (whole numbers: the image carries no float parser).
    pub lambda: u32,
    /// One report line per decision.
    pub trace: bool,
    /// Serve one UAV's turns over the serial line (`link=uart`).
    pub link: bool,
    /// The UAV of `link`.
    pub uav: u8,
}

/// A bad command line.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ArgError {
    /// A word that is not `key=value` with a known key.
    UnknownKey,
    /// `policy=` names no baseline.
    UnknownPolicy,
    /// A number that does not parse or is out of range.
    BadNumber,
    /// Not UTF-8.
    NotText,
    /// `link=` other than `uart`, or an image without the `uart-link` feature.
    NoLink,
}

impl ArgError {
    /// One-line description.
    pub const fn as_str(self) -> &'static str {
        match self {
            ArgError::UnknownKey => {
                "unknown argument (use policy= slots= seed= lambda= trace= link= uav=)"
            }
            #[cfg(feature = "baselines")]
            ArgError::UnknownPolicy => "unknown policy (use tour, ga, nn, rw or dqn)",
            #[cfg(not(feature = "baselines"))]
            ArgError::UnknownPolicy => "unknown policy (this image flies dqn only)",
            ArgError::BadNumber => "bad number (slots >= 1, lambda <= 1000000, trace 0 or 1)",
            ArgError::NotText => "command line is not UTF-8",
            ArgError::NoLink => "link=uart needs an image built with the uart-link feature",
        }
    }
}

impl Settings {
    /// The defaults: Tour (the Q-network without the `baselines` feature), 2000 slots,
    /// seed 1, lambda 25, trace on.
    pub const DEFAULT: Settings = Settings {
        #[cfg(feature = "baselines")]
        policy: PolicyChoice::Baseline(BaselineKind::Tour),
        #[cfg(not(feature = "baselines"))]
        policy: PolicyChoice::Dqn,
        slots: 2000,
        seed: 1,
        lambda: 25,
        trace: true,
        link: false,
        uav: 0,
    };

    /// Parses a command line; the first word (the image's name) is skipped.
    pub fn parse(line: &[u8]) -> Result<Settings, ArgError> {
        let line = core::str::from_utf8(line).map_err(|_| ArgError::NotText)?;
        let mut s = Settings::DEFAULT;
        for word in line.split_ascii_whitespace().skip(1) {
            let (key, value) = word.split_once('=').ok_or(ArgError::UnknownKey)?;
            match key {
                "policy" => {
                    s.policy = PolicyChoice::from_name(value).ok_or(ArgError::UnknownPolicy)?
                }
                "slots" => {
                    s.slots = number(value)
                        .and_then(|n| u32::try_from(n).ok())
                        .filter(|&n| n >= 1)
                        .ok_or(ArgError::BadNumber)?
                }
                "seed" => s.seed = number(value).ok_or(ArgError::BadNumber)?,
                "lambda" => {
                    s.lambda = number(value)
                        .and_then(|n| u32::try_from(n).ok())
                        .filter(|&n| n <= 1_000_000)
                        .ok_or(ArgError::BadNumber)?
                }
                "trace" => {
                    s.trace = match value {
                        "0" => false,
                        "1" => true,
                        _ => return Err(ArgError::BadNumber),
                    }
                }
                "link" => {
                    s.link = match value {
                        "uart" if cfg!(feature = "uart-link") => true,
                        _ => return Err(ArgError::NoLink),
                    }
                }
                "uav" => {
                    s.uav = number(value)
                        .filter(|&n| n < 8)
                        .map(|n| n as u8)
                        .ok_or(ArgError::BadNumber)?
                }
                _ => return Err(ArgError::UnknownKey),
            }
        }
        Ok(s)
    }
}

/// A decimal `u64` (ranges are checked by the callers).
fn number(text: &str) -> Option<u64> {
    if text.is_empty() || text.len() > 20 {
        return None;
    }
    let mut n: u64 = 0;
    for b in text.bytes() {
        let d = b.checked_sub(b'0').filter(|&d| d <= 9)?;
        n = n.checked_mul(10)?.checked_add(u64::from(d))?;
    }
    Some(n)
}
