//! Argument types and their value parsers: what the user types is checked and typed when it
//! is parsed, and a bad value is a usage error (exit code 2) naming the flag.

use clap::builder::PossibleValue;
use clap::ValueEnum;

use crate::contracts::{Backend, BoxFormat, DetectorKind, ToolsSetting};

/// Comma-separated numbers.
pub fn floats(s: &str) -> Result<Vec<f64>, String> {
    s.split(',')
        .map(|v| {
            v.trim()
                .parse::<f64>()
                .map_err(|_| format!("{v:?} is not a number"))
        })
        .collect()
}

fn fixed<const N: usize>(s: &str, what: &str) -> Result<[f64; N], String> {
    let v = floats(s)?;
    <[f64; N]>::try_from(v.as_slice()).map_err(|_| format!("expected {what}"))
}

/// `--roi X0,Y0,X1,Y1`: a box in color pixels.
pub fn roi(s: &str) -> Result<[f64; 4], String> {
    let r = fixed::<4>(s, "X0,Y0,X1,Y1")?;
    if r[2] <= r[0] || r[3] <= r[1] {
        return Err(format!("{r:?}: X1 must exceed X0 and Y1 must exceed Y0"));
    }
    Ok(r)
}

/// `--point U,V`: a color pixel.
pub fn point(s: &str) -> Result<[f64; 2], String> {
    fixed::<2>(s, "U,V")
}

/// `WIDTHxHEIGHT`.
pub fn size(s: &str) -> Result<(u32, u32), String> {
    let bad = || "expected WIDTHxHEIGHT, e.g. 640x480".to_owned();
    let (w, h) = s.split_once(['x', 'X']).ok_or_else(bad)?;
    let parse = |v: &str| v.trim().parse::<u32>().map_err(|_| bad());
    Ok((parse(w)?, parse(h)?))
}

/// `--tools auto|none|LIST`.
pub fn tools(s: &str) -> Result<ToolsSetting, crate::contracts::NotATool> {
    ToolsSetting::parse(s)
}

/// `--frames N`, at least one.
pub fn frame_count(s: &str) -> Result<usize, String> {
    match s.trim().parse::<usize>() {
        Ok(0) => Err("must be at least 1".into()),
        Ok(n) => Ok(n),
        Err(_) => Err(format!("{s:?} is not a whole number")),
    }
}

/// `replay --frames N` and `eval --frames`: 1 to [`MAX_FRAMES`](crate::pipeline::sample::MAX_FRAMES).
pub fn sample_count(s: &str) -> Result<usize, String> {
    let n = frame_count(s)?;
    let max = crate::pipeline::sample::MAX_FRAMES;
    if n > max {
        return Err(format!(
            "at most {max}: the sampled frames are held in memory at once (the paper uses 15)"
        ));
    }
    Ok(n)
}

/// `--prompt-max-side PX`, 64 to 4096.
pub fn prompt_side(s: &str) -> Result<u32, String> {
    match s.trim().parse::<u32>() {
        Ok(n) if (64..=4096).contains(&n) => Ok(n),
        _ => Err("must be between 64 and 4096".into()),
    }
}

/// A positive, finite number.
pub fn positive(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err("must be a positive number".into()),
    }
}

impl ValueEnum for Backend {
    fn value_variants<'a>() -> &'a [Self] {
        Backend::ALL
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        let help = match self {
            Backend::Geometry => "the embedded estimator: fused volume × density prior",
            Backend::Openai => "any OpenAI-compatible chat completions server",
            Backend::Gemini => "Google's generateContent API",
            Backend::Ollama => "Ollama's native /api/chat",
            Backend::Recorded => "the answers recorded in an earlier run file",
        };
        Some(PossibleValue::new(self.name()).help(help))
    }
}

impl ValueEnum for DetectorKind {
    fn value_variants<'a>() -> &'a [Self] {
        DetectorKind::ALL
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        let v = PossibleValue::new(self.name());
        Some(match self {
            DetectorKind::Embedded => v.alias("depth"),
            DetectorKind::GroundingDino => v.alias("grounding_dino"),
            _ => v,
        })
    }
}

impl ValueEnum for crate::contracts::PromptSet {
    fn value_variants<'a>() -> &'a [Self] {
        crate::contracts::PromptSet::ALL
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(PossibleValue::new(self.name()))
    }
}

impl ValueEnum for BoxFormat {
    fn value_variants<'a>() -> &'a [Self] {
        BoxFormat::ALL
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        let v = PossibleValue::new(self.name());
        Some(match self {
            BoxFormat::Qwen3 => v.alias("qwen3-vl").alias("normalized"),
            BoxFormat::Qwen25 => v.aliases(["qwen25", "qwen2_5", "qwen2.5-vl", "absolute"]),
            BoxFormat::Gemini => v,
        })
    }
}

impl ValueEnum for crate::contracts::grasp::GripperKind {
    fn value_variants<'a>() -> &'a [Self] {
        Self::ALL
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        use crate::contracts::grasp::GripperKind as G;
        let help = match self {
            G::Xarm => "UFactory xArm Gripper: position and speed only, about 30 N",
            G::XarmG2 => "xArm Gripper G2: position, speed, force level 1-100",
            G::XarmBio => "xArm BIO Gripper G2: 71-150 mm, force level 1-100",
            G::Robotiq2f85 => "Robotiq 2F-85: position, speed, force registers 0-255",
            G::Generic => "any gripper that takes newtons",
        };
        Some(PossibleValue::new(self.name()).help(help))
    }
}

impl ValueEnum for crate::contracts::grasp::TrialOutcome {
    fn value_variants<'a>() -> &'a [Self] {
        Self::ALL
    }

    fn to_possible_value(&self) -> Option<PossibleValue> {
        Some(PossibleValue::new(self.name()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_checked_when_parsed() {
        assert_eq!(roi("1,2,3,4"), Ok([1.0, 2.0, 3.0, 4.0]));
        assert!(roi("3,2,1,4").unwrap_err().contains("X1 must exceed X0"));
        assert!(roi("1,2,3").unwrap_err().contains("X0,Y0,X1,Y1"));
        assert!(point("1,x").unwrap_err().contains("\"x\" is not a number"));
        assert_eq!(size("640x480"), Ok((640, 480)));
        assert!(size("640by480").is_err());
        assert!(frame_count("0").is_err());
        assert!(prompt_side("32").is_err());
        assert_eq!(BoxFormat::from_str("qwen2_5", true), Ok(BoxFormat::Qwen25));
        assert_eq!(
            DetectorKind::from_str("depth", false),
            Ok(DetectorKind::Embedded)
        );
    }
}

/// Where `--serve` listens: the flags shared by `replay` and `view`.
#[derive(Debug, Clone, clap::Args)]
pub struct ServeArgs {
    /// The web viewer's HTTP port (with --serve).
    #[arg(long, value_name = "PORT", default_value_t = 9090, requires = "serve")]
    pub web_port: u16,
    /// The recording's gRPC port (with --serve).
    #[arg(long, value_name = "PORT", default_value_t = 9876, requires = "serve")]
    pub grpc_port: u16,
    /// The address to serve on (with --serve): 0.0.0.0 lets other machines in.
    #[arg(
        long,
        value_name = "IP",
        default_value = "127.0.0.1",
        requires = "serve"
    )]
    pub bind: String,
}

impl ServeArgs {
    pub fn serve(&self) -> crate::viewer::Serve {
        crate::viewer::Serve {
            bind: self.bind.clone(),
            web_port: self.web_port,
            grpc_port: self.grpc_port,
        }
    }

    /// The same flags, for a command line handed on.
    pub fn to_args(&self) -> [String; 6] {
        [
            "--web-port".to_owned(),
            self.web_port.to_string(),
            "--grpc-port".to_owned(),
            self.grpc_port.to_string(),
            "--bind".to_owned(),
            self.bind.clone(),
        ]
    }
}
