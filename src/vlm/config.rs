//! Model settings: flags, then a named profile from `physquant.toml`, then defaults, merged
//! once into [`ModelSettings`]. API keys come only from the environment: `OPENAI_API_KEY`,
//! `GEMINI_API_KEY`, or the variable a profile names in `api_key_env`.
//!
//! ```toml
//! [profiles.qwen-local]
//! backend = "openai"
//! base_url = "http://127.0.0.1:8000/v1"
//! model = "Qwen/Qwen3-VL-8B-Instruct"
//!
//! [profiles.gemini]
//! backend = "gemini"
//! model = "gemini-2.5-pro"
//! image_model = "gemini-2.5-flash-image"
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use serde::Deserialize;

use super::parse::BoxFormat;
use super::{ApiKey, HttpSettings};

#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConfigFile {
    #[serde(default)]
    pub profiles: BTreeMap<String, Profile>,
}

/// One named set of settings; every field is optional.
#[derive(Debug, Clone, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Profile {
    pub backend: Option<String>,
    pub model: Option<String>,
    pub base_url: Option<String>,
    /// The environment variable holding the API key.
    pub api_key_env: Option<String>,
    pub image_model: Option<String>,
    /// `auto`, `embedded`, `vlm` or `grounding-dino`.
    pub detector: Option<String>,
    pub detector_url: Option<String>,
    /// `qwen3`, `qwen2.5` or `gemini`.
    pub box_format: Option<String>,
    pub timeout_s: Option<f64>,
    pub max_retries: Option<u32>,
    pub max_image_side: Option<u32>,
    pub concurrency: Option<usize>,
}

impl Profile {
    /// `self` with the unset fields taken from `under`.
    pub fn over(self, under: Profile) -> Profile {
        Profile {
            backend: self.backend.or(under.backend),
            model: self.model.or(under.model),
            base_url: self.base_url.or(under.base_url),
            api_key_env: self.api_key_env.or(under.api_key_env),
            image_model: self.image_model.or(under.image_model),
            detector: self.detector.or(under.detector),
            detector_url: self.detector_url.or(under.detector_url),
            box_format: self.box_format.or(under.box_format),
            timeout_s: self.timeout_s.or(under.timeout_s),
            max_retries: self.max_retries.or(under.max_retries),
            max_image_side: self.max_image_side.or(under.max_image_side),
            concurrency: self.concurrency.or(under.concurrency),
        }
    }
}

/// Where the config file is looked for when `--config` is not given.
pub fn default_config_paths() -> Vec<PathBuf> {
    let mut v = vec![PathBuf::from("physquant.toml")];
    if let Some(x) = std::env::var_os("XDG_CONFIG_HOME") {
        v.push(PathBuf::from(x).join("physquant/physquant.toml"));
    } else if let Some(h) = std::env::var_os("HOME") {
        v.push(PathBuf::from(h).join(".config/physquant/physquant.toml"));
    }
    v
}

pub fn load_config(path: Option<&Path>) -> anyhow::Result<ConfigFile> {
    let found = match path {
        Some(p) => Some(p.to_path_buf()),
        None => default_config_paths().into_iter().find(|p| p.is_file()),
    };
    let Some(p) = found else {
        return Ok(ConfigFile::default());
    };
    let text = std::fs::read_to_string(&p)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", p.display()))?;
    toml::from_str(&text)
        .map_err(|e| anyhow::anyhow!("{} is not a valid physquant.toml: {e}", p.display()))
}

/// Which detector proposes the target's box.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Detector {
    /// The VLM grounds the target when the object-detection tool is used; else embedded.
    Auto,
    /// The depth detector alone.
    Embedded,
    /// The VLM grounds the label in each frame; the depth mask refines its box.
    Vlm,
    /// A self-hosted Roboflow Inference server.
    GroundingDino { url: String },
}

impl Detector {
    pub fn name(&self) -> &'static str {
        match self {
            Detector::Auto => "auto",
            Detector::Embedded => "embedded",
            Detector::Vlm => "vlm",
            Detector::GroundingDino { .. } => "grounding-dino",
        }
    }
}

/// Everything a model backend needs, resolved.
#[derive(Debug, Clone)]
pub struct ModelSettings {
    /// `openai`, `gemini`, `ollama` or `recorded`.
    pub backend: String,
    pub model: Option<String>,
    pub base_url: String,
    pub key: ApiKey,
    /// Where the key came from (for messages; never the key itself).
    pub key_source: Option<String>,
    pub image_model: Option<String>,
    pub detector: Detector,
    pub box_format: Option<BoxFormat>,
    pub http: HttpSettings,
    pub max_image_side: u32,
    pub concurrency: usize,
    /// `recorded`: the run file with the exchanges.
    pub recorded_from: Option<PathBuf>,
}

/// Resolves a profile (flags already merged over it) into settings; checks the key before any
/// work starts.
pub fn resolve(p: &Profile, recorded_from: Option<PathBuf>) -> anyhow::Result<ModelSettings> {
    let backend = p.backend.clone().unwrap_or_else(|| "geometry".into());
    let (default_url, key_var) = match backend.as_str() {
        "openai" => (super::openai::DEFAULT_BASE_URL, Some("OPENAI_API_KEY")),
        "gemini" => (super::gemini::DEFAULT_BASE_URL, Some("GEMINI_API_KEY")),
        "ollama" => (super::ollama::DEFAULT_BASE_URL, None),
        "recorded" => ("", None),
        other => {
            anyhow::bail!("unknown backend {other:?} (geometry, openai, gemini, ollama, recorded)")
        }
    };
    let base_url = p.base_url.clone().unwrap_or_else(|| default_url.to_owned());
    let var = p.api_key_env.clone().or(key_var.map(str::to_owned));
    let key = var
        .as_ref()
        .and_then(|v| std::env::var(v).ok())
        .filter(|k| !k.trim().is_empty());
    let needs_key = match backend.as_str() {
        "gemini" => true,
        // Local OpenAI-compatible servers (vLLM, llama-server, Ollama, LM Studio) take no key;
        // the OpenAI API does, and so does anything a profile names a key variable for.
        "openai" => base_url == super::openai::DEFAULT_BASE_URL || p.api_key_env.is_some(),
        _ => p.api_key_env.is_some(),
    };
    if needs_key && key.is_none() {
        anyhow::bail!(
            "the {backend} backend needs an API key in the environment variable {} (keys are read \
             only from the environment)",
            var.as_deref().unwrap_or("?")
        );
    }
    let model = p.model.clone();
    if model.is_none() && backend != "recorded" {
        anyhow::bail!(
            "the {backend} backend needs --model (or `model` in a physquant.toml profile)"
        );
    }
    let detector = match p.detector.as_deref().unwrap_or("auto") {
        "auto" => Detector::Auto,
        "embedded" | "depth" => Detector::Embedded,
        "vlm" => Detector::Vlm,
        "grounding-dino" | "grounding_dino" => Detector::GroundingDino {
            url: match (&p.detector_url, backend.as_str()) {
                (Some(u), _) => u.clone(),
                // Its answers are in the run file.
                (None, "recorded") => String::new(),
                (None, _) => anyhow::bail!("--detector grounding-dino needs --detector-url URL"),
            },
        },
        other => anyhow::bail!("unknown detector {other:?} (auto, embedded, vlm, grounding-dino)"),
    };
    let box_format =
        match &p.box_format {
            Some(f) => Some(BoxFormat::parse(f).ok_or_else(|| {
                anyhow::anyhow!("unknown box format {f:?} (qwen3, qwen2.5, gemini)")
            })?),
            None => None,
        };
    let timeout = p.timeout_s.unwrap_or(120.0);
    if !(timeout > 0.0 && timeout.is_finite()) {
        anyhow::bail!("the timeout must be a positive number of seconds");
    }
    Ok(ModelSettings {
        backend,
        model,
        base_url,
        key: ApiKey::new(key.unwrap_or_default()),
        key_source: var,
        image_model: p.image_model.clone(),
        detector,
        box_format,
        http: HttpSettings {
            timeout: Duration::from_secs_f64(timeout),
            max_retries: p.max_retries.unwrap_or(4),
            retry_budget: Duration::from_secs_f64((timeout * 2.0).max(30.0)),
            backoff: Duration::from_millis(500),
        },
        max_image_side: p.max_image_side.unwrap_or(1024).clamp(64, 4096),
        concurrency: p.concurrency.unwrap_or(4).clamp(1, 64),
        recorded_from,
    })
}

/// The backend client for these settings.
pub fn client(s: &ModelSettings) -> anyhow::Result<super::Client> {
    let http = super::http_client()?;
    Ok(match s.backend.as_str() {
        "openai" => super::Client::OpenAi(super::openai::OpenAi {
            base_url: s.base_url.clone(),
            model: s.model.clone().unwrap_or_default(),
            key: s.key.clone(),
            http,
            settings: s.http.clone(),
        }),
        "gemini" => super::Client::Gemini(super::gemini::Gemini {
            base_url: s.base_url.clone(),
            model: s.model.clone().unwrap_or_default(),
            image_model: s.image_model.clone(),
            key: s.key.clone(),
            http,
            settings: s.http.clone(),
        }),
        "ollama" => super::Client::Ollama(super::ollama::Ollama {
            base_url: s.base_url.clone(),
            model: s.model.clone().unwrap_or_default(),
            http,
            settings: s.http.clone(),
        }),
        "recorded" => {
            let path = s.recorded_from.as_ref().ok_or_else(|| {
                anyhow::anyhow!(
                    "--backend recorded needs a run file: replay one, or give --recorded RUN.mcap"
                )
            })?;
            super::Client::Recorded(super::recorded::Recorded::open(path)?)
        }
        other => anyhow::bail!("{other} is not a model backend"),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn profiles_reject_unknown_keys_and_merge_under_flags() {
        let c: ConfigFile =
            toml::from_str("[profiles.a]\nbackend = \"ollama\"\nmodel = \"m\"\n").unwrap();
        let flags = Profile {
            model: Some("flag".into()),
            ..Profile::default()
        };
        let p = flags.over(c.profiles["a"].clone());
        assert_eq!(
            (p.backend.as_deref(), p.model.as_deref()),
            (Some("ollama"), Some("flag"))
        );
        assert!(toml::from_str::<ConfigFile>("[profiles.a]\nbakend = \"x\"\n").is_err());
    }

    #[test]
    fn a_missing_key_is_an_error_before_any_work() {
        let p = Profile {
            backend: Some("gemini".into()),
            model: Some("m".into()),
            api_key_env: Some("PHYSQUANT_TEST_SURELY_UNSET_KEY".into()),
            ..Profile::default()
        };
        let err = resolve(&p, None).unwrap_err().to_string();
        assert!(err.contains("PHYSQUANT_TEST_SURELY_UNSET_KEY"), "{err}");
        // A local OpenAI-compatible server needs none.
        let local = Profile {
            backend: Some("openai".into()),
            model: Some("m".into()),
            base_url: Some("http://127.0.0.1:1/v1".into()),
            ..Profile::default()
        };
        assert!(resolve(&local, None).is_ok());
    }
}
