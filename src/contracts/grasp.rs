//! From mass to grasp: the grip-force plan (`grasp plan`, `replay --gripper`, the
//! `/physquant/grasp` channel, the summary's `grasp` key) and the record of one grasp trial.

use serde::{Deserialize, Serialize};

use super::warning::named_enum;

named_enum! {
    /// The grippers a plan is made for.
    pub enum GripperKind {
        /// UFactory's stock xArm Gripper: position and speed only, no force setting.
        Xarm = "xarm",
        /// xArm Gripper G2: position (mm), speed and a force level 1–100.
        XarmG2 = "xarm-g2",
        /// xArm BIO Gripper G2: position 71–150 mm, speed and a force level 1–100.
        XarmBio = "xarm-bio",
        /// Robotiq 2F-85: position, speed and force registers 0–255.
        Robotiq2f85 = "robotiq-2f85",
        /// Any gripper that takes a force in newtons.
        Generic = "generic",
    }
}

named_enum! {
    /// How a grasp trial ended.
    pub enum TrialOutcome {
        /// Lifted and held.
        Success = "success",
        /// Lifted, but the object slid between the pads.
        Slip = "slip",
        /// The object fell.
        Drop = "drop",
        /// The object was deformed or broken by the grip.
        Crush = "crush",
    }
}

/// What a plan is asked for: the grasp's parameters (flags, or their defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspSettings {
    pub gripper: GripperKind,
    /// Friction coefficient between pad and object; None: from the surface table.
    pub mu: Option<f64>,
    /// Safety factor S on the friction force.
    pub safety: f64,
    /// Peak upward acceleration of the lift, m/s².
    pub accel_m_s2: f64,
    /// How far the pads close past the measured width (m).
    pub squeeze_m: f64,
    /// A measured level → newtons curve for the gripper's force setting.
    pub calibration: Option<Calibration>,
}

impl Default for GraspSettings {
    fn default() -> Self {
        Self {
            gripper: GripperKind::Generic,
            mu: None,
            safety: 2.0,
            accel_m_s2: 2.0,
            squeeze_m: 0.005,
            calibration: None,
        }
    }
}

/// A force-setting calibration: (setting, newtons) points, both strictly increasing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    /// Where it was read from.
    pub source: String,
    pub points: Vec<[f64; 2]>,
}

/// The object a plan grips.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspObject {
    /// The mass the force is planned for.
    pub mass_kg: f64,
    /// Where that mass came from ("--mass-kg", "the upper end of the estimate's interval").
    pub mass_source: String,
    /// The label, for the surface's friction.
    pub label: Option<String>,
    /// The container material from the mass model ("paperboard", "glass"), if known.
    pub material: Option<String>,
    /// Width between the pads (the footprint's smaller side), m.
    pub width_m: Option<f64>,
    /// Height above the support plane, m.
    pub height_m: Option<f64>,
}

/// The gripper's force setting that gives the planned force.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ForceSetting {
    /// The parameter's name in the gripper's SDK ("force", "rFR").
    pub name: String,
    /// The value to send, rounded up so the force is at least the planned one.
    pub value: f64,
    /// The setting's range.
    pub range: [f64; 2],
    /// Newtons the setting gives by the curve used.
    pub gives_n: f64,
    /// The curve used: a calibration file, or the maker's published range read as linear.
    pub curve: String,
    /// Whether the curve was measured on this gripper.
    pub calibrated: bool,
}

/// The payload to declare to the arm after pickup.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Payload {
    pub mass_kg: f64,
    /// Centre of gravity in the tool frame, mm (z along the approach).
    pub center_of_gravity_mm: [f64; 3],
    pub command: String,
}

/// A grip-force plan for a two-finger friction grasp.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspPlan {
    pub gripper: GripperKind,
    /// The force model, as a formula.
    pub model: String,
    pub assumptions: Vec<String>,
    pub object: GraspObject,
    pub mu: f64,
    pub mu_source: String,
    pub safety: f64,
    pub accel_m_s2: f64,
    pub g_m_s2: f64,
    /// Total normal grip force (both pads), N.
    pub force_total_n: f64,
    /// Normal force at each of the two contacts, N.
    pub force_per_contact_n: f64,
    /// The most the gripper can squeeze with, N (None: not known).
    pub max_force_n: Option<f64>,
    /// Whether the gripper can give the planned force and fits the object (null: its limit
    /// is not known).
    pub feasible: Option<bool>,
    /// Opening to close to (m): the width less the squeeze margin.
    pub close_to_m: Option<f64>,
    pub force_setting: Option<ForceSetting>,
    /// The SDK calls a user would send, in order.
    pub commands: Vec<String>,
    pub payload: Option<Payload>,
    /// What stops the plan or weakens it, in words.
    pub notes: Vec<String>,
}

/// One sample of gripper telemetry (a line of `--telemetry FILE.jsonl`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TelemetrySample {
    /// Seconds since the trial's start (or since the Unix epoch, when above 1e9).
    pub t: f64,
    /// Opening between the pads, mm.
    #[serde(default)]
    pub position_mm: Option<f64>,
    /// Motor current, A.
    #[serde(default)]
    pub current_a: Option<f64>,
    /// Measured grip force, N.
    #[serde(default)]
    pub force_n: Option<f64>,
    /// Whether the object is off the table.
    #[serde(default)]
    pub lifted: Option<bool>,
}

/// What the telemetry of a trial shows, in a few numbers.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TelemetryStats {
    pub samples: usize,
    pub duration_s: f64,
    pub peak_force_n: Option<f64>,
    pub peak_current_a: Option<f64>,
    pub min_position_mm: Option<f64>,
    /// Seconds from the start to the first sample with the object lifted.
    pub lifted_at_s: Option<f64>,
    /// Seconds the object stayed lifted before the last lifted sample.
    pub held_s: Option<f64>,
}

/// One grasp trial (the `/trial/record` channel of a trial MCAP).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialRecord {
    pub outcome: TrialOutcome,
    /// How the grip was chosen ("physquant", "fixed-20N"): trials are compared by it.
    pub method: String,
    pub capture: String,
    pub run: String,
    pub object: Option<String>,
    /// The run's mass estimate, kg.
    pub estimate_kg: Option<f64>,
    /// The object's true mass, kg (flag, capture metadata or run summary).
    pub true_mass_kg: Option<f64>,
    /// estimate / truth.
    pub mass_ratio: Option<f64>,
    /// The grip-force plan of the run (what physquant proposed).
    pub plan: Option<GraspPlan>,
    /// The total grip force actually commanded, N, when it was not the plan's (a fixed-force
    /// baseline, say).
    #[serde(default)]
    pub commanded_force_n: Option<f64>,
    pub notes: Option<String>,
    pub telemetry: TelemetryStats,
}
