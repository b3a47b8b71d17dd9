//! `physquant grasp plan`: the grip force for a mass, or for a run file's estimate, and the
//! commands that set it on a gripper.

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};

use super::{args, print, usage, Outcome};
use crate::contracts::grasp::{GraspObject, GraspSettings, GripperKind};
use crate::gripper as grasp;

#[derive(Debug, Subcommand)]
pub enum GraspCommand {
    /// The total normal grip force F >= m(g+a)S/mu for a two-finger friction grasp, the force
    /// per pad, and the gripper commands that apply it.
    Plan(PlanArgs),
}

/// The grasp's parameters, shared by `grasp plan` and `replay --gripper`.
#[derive(Debug, Args, Clone, Default)]
pub struct GripArgs {
    /// Friction coefficient between pad and object (default: from the object's surface
    /// material, else 0.5).
    #[arg(long, value_parser = args::positive)]
    pub mu: Option<f64>,
    /// Safety factor S on the friction force.
    #[arg(long, default_value_t = 2.0, value_parser = args::positive)]
    pub safety: f64,
    /// Peak upward acceleration of the lift, m/s².
    #[arg(long, value_name = "M_S2", default_value_t = 2.0, value_parser = non_negative)]
    pub accel: f64,
    /// A measured force-setting curve: lines of `setting,newtons` (or a JSON list of pairs).
    #[arg(long, value_name = "FILE")]
    pub calibration: Option<PathBuf>,
    /// How far the pads close past the object's width, mm.
    #[arg(long, value_name = "MM", default_value_t = 5.0, value_parser = non_negative)]
    pub squeeze_mm: f64,
}

fn non_negative(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err("must be a number of at least 0".into()),
    }
}

impl GripArgs {
    /// The settings for `gripper`, with the calibration file read and checked.
    pub fn settings(&self, gripper: GripperKind) -> anyhow::Result<GraspSettings> {
        let calibration = match &self.calibration {
            Some(path) => {
                let text = std::fs::read_to_string(path).map_err(|e| {
                    usage(format!(
                        "cannot read the calibration {}: {e}",
                        path.display()
                    ))
                })?;
                Some(
                    grasp::parse_calibration(&path.display().to_string(), &text)
                        .map_err(|e| usage(e.to_string()))?,
                )
            }
            None => None,
        };
        Ok(GraspSettings {
            gripper,
            mu: self.mu,
            safety: self.safety,
            accel_m_s2: self.accel,
            squeeze_m: self.squeeze_mm / 1000.0,
            calibration,
        })
    }
}

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("mass").required(true).args(["mass_kg", "from"])))]
pub struct PlanArgs {
    /// The object's mass.
    #[arg(long, value_name = "KG", value_parser = args::positive)]
    pub mass_kg: Option<f64>,
    /// A run file of `replay --results`: the upper end of its estimate's interval, and its
    /// measured width and height.
    #[arg(long, value_name = "RUN.mcap")]
    pub from: Option<PathBuf>,
    /// The gripper.
    #[arg(long, value_enum, default_value = "generic")]
    pub gripper: GripperKind,
    /// The object's width between the pads, mm (default: the run file's measured width).
    #[arg(long, value_name = "MM", value_parser = args::positive)]
    pub width_mm: Option<f64>,
    /// The object's height, mm, for the payload's centre of gravity (default: the run
    /// file's).
    #[arg(long, value_name = "MM", value_parser = args::positive)]
    pub height_mm: Option<f64>,
    /// The object's label, for its surface's friction (default: the run file's).
    #[arg(long)]
    pub object: Option<String>,
    #[command(flatten)]
    pub grip: GripArgs,
    /// Print the plan as one JSON object.
    #[arg(long)]
    pub json: bool,
}

pub fn run(command: GraspCommand) -> anyhow::Result<Outcome> {
    match command {
        GraspCommand::Plan(args) => plan(args),
    }
}

/// The object from the flags, over a run file's summary when one is given.
fn object(args: &PlanArgs) -> anyhow::Result<GraspObject> {
    let mut o = match (&args.from, args.mass_kg) {
        (Some(path), None) => from_run(path)?,
        (None, Some(kg)) => GraspObject {
            mass_kg: kg,
            mass_source: "--mass-kg".into(),
            label: None,
            material: None,
            width_m: None,
            height_m: None,
        },
        _ => return Err(usage("give one of --mass-kg and --from")),
    };
    if let Some(label) = &args.object {
        o.label = Some(label.clone());
        o.material = crate::pipeline::mass::surface_material(label).map(str::to_owned);
    }
    if let Some(w) = args.width_mm {
        o.width_m = Some(w / 1000.0);
    }
    if let Some(h) = args.height_mm {
        o.height_m = Some(h / 1000.0);
    }
    Ok(o)
}

fn from_run(path: &Path) -> anyhow::Result<GraspObject> {
    let summary = crate::results::read_summary(path)?;
    crate::pipeline::grasp_object(&summary, &path.display().to_string()).ok_or_else(|| {
        anyhow::anyhow!(
            "{}: the run has no mass estimate (its answer was not parsed); give --mass-kg",
            path.display()
        )
    })
}

fn plan(args: PlanArgs) -> anyhow::Result<Outcome> {
    let settings = args.grip.settings(args.gripper)?;
    let plan = grasp::plan(&object(&args)?, &settings);
    if plan.feasible == Some(false) {
        tracing::warn!("the plan is not feasible: {}", plan.notes.join("; "));
    }
    if args.json {
        print(&format!("{}\n", serde_json::to_string_pretty(&plan)?))?;
    } else {
        print(&grasp::describe(&plan))?;
    }
    Ok(Outcome::Clean)
}
