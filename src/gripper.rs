//! From mass to grasp: the grip force a two-finger friction grasp needs, and the commands
//! that set it on a real gripper.
//!
//! The model: an object of mass m held between two parallel pads and lifted with an upward
//! acceleration a. Each pad presses with a normal force N and can hold up to μN by Coulomb
//! friction; the two hold m(g + a) with a safety factor S when 2μN ≥ m(g + a)S, so the total
//! normal force F = 2N ≥ m(g + a)S/μ. Assumed: the pads close through the centre of mass (no
//! torque to resist), the load is shared equally, the contact is dry, and μ is static
//! friction. Grippers' rated grip forces are compared with the total F, the sum over the
//! jaws as catalogues define gripping force (SCHUNK's, for one).

use crate::contracts::grasp::{
    Calibration, ForceSetting, GraspObject, GraspPlan, GraspSettings, GripperKind, Payload,
};
use crate::contracts::Summary;

/// Standard gravity (CGPM 1901), m/s².
pub const G: f64 = 9.80665;

/// The force model as written in every plan.
pub const MODEL: &str = "F_total >= m (g + a) S / mu; each of the two pads presses F_total / 2";

/// Static friction of an elastomer pad (rubber, silicone, polyurethane fingertips) on dry,
/// clean surfaces, by the object's outer material. Dry rubber on smooth hard surfaces
/// measures 0.5 to above 1 (Engineering ToolBox, "Friction and Friction Coefficients";
/// Marks' Standard Handbook for Mechanical Engineers, 11th ed., table 3.2.1); printed and
/// varnished board, glazed ceramic and smooth plastics slip more when dusty or damp. The
/// values are the low ends of those ranges, rounded down: a plan should hold on a bad day.
/// Measure your own pair (a tilt test: μ = tan of the angle at which it slides) and pass
/// `--mu`.
pub const FRICTION: &[(&str, f64)] = &[
    ("paperboard", 0.5),
    ("wood", 0.5),
    ("plastic", 0.4),
    ("glass", 0.4),
    ("ceramic", 0.4),
    ("steel", 0.4),
    ("aluminium", 0.4),
];

/// μ when the surface is unknown (the low end for elastomer pads on hard surfaces).
pub const DEFAULT_MU: f64 = 0.5;

/// The pads' centre (the TCP) sits this far below the object's top in a grasp from above.
const PAD_DEPTH_M: f64 = 0.015;

/// A gripper's force setting: its SDK name, its range, and the published force range it
/// spans (read as linear when no calibration is given), if any.
#[derive(Clone, Copy)]
struct Setting {
    name: &'static str,
    range: [f64; 2],
    published_n: Option<[f64; 2]>,
}

/// What one gripper can do and how it is told.
struct Profile {
    name: &'static str,
    /// Rated grip force, N (None: not published).
    max_force_n: Option<f64>,
    /// The opening range, m.
    opening_m: [f64; 2],
    setting: Option<Setting>,
    /// Gripper mass (kg) and centre of gravity above the flange (mm), and the TCP's
    /// distance from the flange (mm), when published.
    tool: Option<(f64, f64, f64)>,
}

fn profile(kind: GripperKind) -> Profile {
    match kind {
        // UFactory xArm Gripper: 0–850 position units over an 85 mm stroke; the current
        // limit gives about 30 N; 0.82 kg with its centre of gravity 48 mm and its TCP
        // 172 mm from the flange (UFactory's xArm user manual, end-effector parameters).
        GripperKind::Xarm => Profile {
            name: "xArm Gripper",
            max_force_n: Some(30.0),
            opening_m: [0.0, 0.085],
            setting: None,
            tool: Some((0.82, 48.0, 172.0)),
        },
        // xArm Gripper G2: position 0–84 mm, speed 15–225 mm/s, force level 1–100 (SDK).
        GripperKind::XarmG2 => Profile {
            name: "xArm Gripper G2",
            max_force_n: None,
            opening_m: [0.0, 0.084],
            setting: Some(Setting {
                name: "force",
                range: [1.0, 100.0],
                published_n: None,
            }),
            tool: None,
        },
        // xArm BIO Gripper G2: position 71–150 mm, speed 500–4500, force level 1–100 (SDK).
        GripperKind::XarmBio => Profile {
            name: "xArm BIO Gripper G2",
            max_force_n: None,
            opening_m: [0.071, 0.150],
            setting: Some(Setting {
                name: "force",
                range: [1.0, 100.0],
                published_n: None,
            }),
            tool: None,
        },
        // Robotiq 2F-85: 85 mm stroke, grip force 20–235 N over the force register 0–255
        // (Robotiq 2F-85 & 2F-140 instruction manual, specifications).
        GripperKind::Robotiq2f85 => Profile {
            name: "Robotiq 2F-85",
            max_force_n: Some(235.0),
            opening_m: [0.0, 0.085],
            setting: Some(Setting {
                name: "force",
                range: [0.0, 255.0],
                published_n: Some([20.0, 235.0]),
            }),
            tool: None,
        },
        GripperKind::Generic => Profile {
            name: "generic gripper",
            max_force_n: None,
            opening_m: [0.0, f64::INFINITY],
            setting: None,
            tool: None,
        },
    }
}

/// The total normal grip force (N) for mass `m` (kg), friction `mu`, safety `s`, lift
/// acceleration `a` (m/s²).
pub fn total_force_n(m: f64, mu: f64, s: f64, a: f64) -> f64 {
    m * (G + a) * s / mu
}

/// μ for an object's surface material; None when the table has no such material.
pub fn friction_for(material: &str) -> Option<f64> {
    FRICTION
        .iter()
        .find(|(name, _)| *name == material)
        .map(|(_, mu)| *mu)
}

/// Why a calibration file cannot be used; each names the file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CalibrationError {
    #[error("{file}: not a JSON list of [setting, newtons] pairs: {detail}")]
    NotJson { file: String, detail: String },
    #[error("{file}: line {line}: expected `setting,newtons`, found {text:?}")]
    BadLine {
        file: String,
        line: usize,
        text: String,
    },
    #[error("{file}: a calibration needs at least two points, found {found}")]
    TooFewPoints { file: String, found: usize },
    #[error("{file}: the point {point:?} is not a finite number")]
    NotFinite { file: String, point: [f64; 2] },
    #[error(
        "{file}: not monotone: {before:?} is followed by {after:?} (settings and newtons must \
         both increase)"
    )]
    NotMonotone {
        file: String,
        before: [f64; 2],
        after: [f64; 2],
    },
}

/// Reads a calibration curve: lines of `setting,newtons` (a header line and `#` comments
/// are allowed), or a JSON list of `[setting, newtons]` pairs. Both columns must increase
/// strictly, or the curve cannot be inverted: such a file is refused with the offending row.
pub fn parse_calibration(source: &str, text: &str) -> Result<Calibration, CalibrationError> {
    let file = || source.to_owned();
    let trimmed = text.trim_start();
    let points: Vec<[f64; 2]> = if trimmed.starts_with('[') {
        serde_json::from_str(trimmed).map_err(|e| CalibrationError::NotJson {
            file: file(),
            detail: e.to_string(),
        })?
    } else {
        let mut points = Vec::new();
        for (i, line) in text.lines().enumerate() {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let cols: Vec<&str> = line.split([',', '\t', ';']).map(str::trim).collect();
            let nums: Option<Vec<f64>> = cols.iter().map(|c| c.parse::<f64>().ok()).collect();
            match nums {
                Some(v) if v.len() == 2 => points.push([v[0], v[1]]),
                _ if points.is_empty() && i == 0 => continue, // a header
                _ => {
                    return Err(CalibrationError::BadLine {
                        file: file(),
                        line: i + 1,
                        text: line.to_owned(),
                    })
                }
            }
        }
        points
    };
    if points.len() < 2 {
        return Err(CalibrationError::TooFewPoints {
            file: file(),
            found: points.len(),
        });
    }
    if let Some(p) = points
        .iter()
        .find(|p| !p[0].is_finite() || !p[1].is_finite())
    {
        return Err(CalibrationError::NotFinite {
            file: file(),
            point: *p,
        });
    }
    for w in points.windows(2) {
        if w[1][0] <= w[0][0] || w[1][1] <= w[0][1] {
            return Err(CalibrationError::NotMonotone {
                file: file(),
                before: w[0],
                after: w[1],
            });
        }
    }
    Ok(Calibration {
        source: source.to_owned(),
        points,
    })
}

/// The newtons a setting gives, by linear interpolation between calibration points (and
/// the end segments' lines beyond them).
pub fn newtons_at(points: &[[f64; 2]], setting: f64) -> f64 {
    let i = points
        .windows(2)
        .position(|w| setting <= w[1][0])
        .unwrap_or(points.len().saturating_sub(2));
    let (a, b) = (points[i], points[i + 1]);
    a[1] + (setting - a[0]) * (b[1] - a[1]) / (b[0] - a[0])
}

/// The smallest setting whose interpolated force is at least `newtons`; None above the
/// curve's last point.
pub fn setting_for(points: &[[f64; 2]], newtons: f64) -> Option<f64> {
    let last = points.last()?;
    if newtons > last[1] {
        return None;
    }
    if newtons <= points[0][1] {
        return Some(points[0][0]);
    }
    let w = points.windows(2).find(|w| newtons <= w[1][1])?;
    let (a, b) = (w[0], w[1]);
    Some(a[0] + (newtons - a[1]) * (b[0] - a[0]) / (b[1] - a[1]))
}

/// Makes the plan for one object.
pub fn plan(object: &GraspObject, settings: &GraspSettings) -> GraspPlan {
    let p = profile(settings.gripper);
    let mut notes = Vec::new();
    let surface = object.material.clone();
    let (mu, mu_source) = match (settings.mu, surface.as_deref().and_then(friction_for)) {
        (Some(mu), _) => (mu, "--mu".to_owned()),
        (None, Some(mu)) => (
            mu,
            format!(
                "elastomer pad on {} (table, low end of dry static friction)",
                surface.as_deref().unwrap_or_default()
            ),
        ),
        (None, None) => (
            DEFAULT_MU,
            "default: no surface known (elastomer pad on a hard surface, low end)".to_owned(),
        ),
    };
    let total = total_force_n(object.mass_kg, mu, settings.safety, settings.accel_m_s2);
    let close_to = object.width_m.map(|w| (w - settings.squeeze_m).max(0.0));
    let setting = force_setting(&p, settings.calibration.as_ref(), total, &mut notes);
    let max = settings
        .calibration
        .as_ref()
        .and_then(|c| c.points.last().map(|l| l[1]))
        .or(p.max_force_n);
    let mut feasible = max.map(|m| total <= m);
    if let Some(m) = max.filter(|m| total > *m) {
        notes.push(format!(
            "the {} cannot hold this object: it needs {total:.1} N in total, the gripper gives \
             at most {m:.0} N; use a gripper with a force setting, a higher μ (pads), a gentler \
             lift, or a lower safety factor if you accept the risk",
            p.name
        ));
    }
    if let Some(w) = object.width_m {
        if w > p.opening_m[1] || close_to.is_some_and(|c| c < p.opening_m[0]) {
            feasible = Some(false);
            notes.push(format!(
                "the object is {:.0} mm wide; the {} opens from {:.0} to {:.0} mm",
                w * 1000.0,
                p.name,
                p.opening_m[0] * 1000.0,
                p.opening_m[1] * 1000.0
            ));
        }
    } else {
        notes.push(
            "no object width: the closing target is not known (give --width-mm, or plan from a \
             run file with a measured size)"
                .to_owned(),
        );
    }
    let payload = payload(&p, object, settings.gripper, &mut notes);
    let commands = commands(
        settings.gripper,
        close_to,
        setting.as_ref(),
        total,
        &payload,
    );
    GraspPlan {
        gripper: settings.gripper,
        model: MODEL.to_owned(),
        assumptions: vec![
            "two parallel pads close through the centre of mass: no torque to resist".into(),
            "the load is shared equally by the pads; Coulomb friction, dry contact".into(),
            format!(
                "a vertical lift with a peak upward acceleration of {} m/s²",
                settings.accel_m_s2
            ),
            "the gripper's rated force is the total over both jaws".into(),
        ],
        object: object.clone(),
        mu,
        mu_source,
        safety: settings.safety,
        accel_m_s2: settings.accel_m_s2,
        g_m_s2: G,
        force_total_n: total,
        force_per_contact_n: total / 2.0,
        max_force_n: max,
        feasible,
        close_to_m: close_to,
        force_setting: setting,
        commands,
        payload,
        notes,
    }
}

/// The object a replay measured: the upper end of the estimate's interval (the grip must
/// hold the heaviest mass the estimate allows), the footprint's width and the height.
pub fn object_of(summary: &Summary, source: &str, material: Option<&str>) -> Option<GraspObject> {
    let (mass, mass_source) = match (summary.mass_interval_kg, summary.mass_kg) {
        (Some([lo, hi]), Some(m)) => (
            hi,
            format!(
                "the upper end of the estimate's interval ({} kg, interval {lo:.3}–{hi:.3} kg) of {source}",
                (m * 1000.0).round() / 1000.0
            ),
        ),
        (None, Some(m)) => (m, format!("the estimate of {source} (it has no interval)")),
        _ => return None,
    };
    Some(GraspObject {
        mass_kg: mass,
        mass_source,
        label: summary.object.clone(),
        material: material.map(str::to_owned),
        width_m: summary.size_m.map(|s| s.width),
        height_m: summary.size_m.map(|s| s.height),
    })
}

/// The plan in words (markdown): what `grasp plan` prints and the viewer's grasp panel.
pub fn describe(p: &GraspPlan) -> String {
    let mut md = format!("# Grip force for the {}\n\n", profile(p.gripper).name);
    md.push_str(&format!(
        "- **Force**: {:.1} N in total, {:.1} N per pad.\n",
        p.force_total_n, p.force_per_contact_n
    ));
    md.push_str(&format!(
        "- **Mass**: {:.3} kg ({}).\n",
        p.object.mass_kg, p.object.mass_source
    ));
    md.push_str(&format!(
        "- **Model**: `{}` with m = {:.3} kg, g = {} m/s², a = {} m/s², S = {}, μ = {} ({}).\n",
        p.model, p.object.mass_kg, p.g_m_s2, p.accel_m_s2, p.safety, p.mu, p.mu_source
    ));
    let verdict = match (p.feasible, p.max_force_n) {
        (Some(true), Some(m)) => format!("feasible (the gripper gives up to {m:.0} N)"),
        (Some(true), None) => "feasible".to_owned(),
        (Some(false), _) => "**not feasible** (see the notes)".to_owned(),
        (None, _) => "not known: the gripper's limit is not published".to_owned(),
    };
    md.push_str(&format!("- **Feasible**: {verdict}.\n"));
    if let Some(c) = p.close_to_m {
        md.push_str(&format!(
            "- **Close to**: {:.1} mm (width {:.1} mm less the squeeze margin).\n",
            c * 1000.0,
            p.object.width_m.unwrap_or(0.0) * 1000.0
        ));
    }
    if let Some(s) = &p.force_setting {
        md.push_str(&format!(
            "- **Force setting**: {} = {} (range {}–{}; gives {:.1} N by {}).\n",
            s.name, s.value, s.range[0], s.range[1], s.gives_n, s.curve
        ));
    }
    if let Some(pay) = &p.payload {
        md.push_str(&format!(
            "- **Payload after pickup**: {:.3} kg, centre of gravity {:?} mm.\n",
            pay.mass_kg, pay.center_of_gravity_mm
        ));
    }
    md.push_str("\n## Commands\n\n```python\n");
    for c in &p.commands {
        md.push_str(c);
        md.push('\n');
    }
    md.push_str("```\n\n## Assumptions\n\n");
    for a in &p.assumptions {
        md.push_str(&format!("- {a}\n"));
    }
    if !p.notes.is_empty() {
        md.push_str("\n## Notes\n\n");
        for n in &p.notes {
            md.push_str(&format!("- {n}\n"));
        }
    }
    md
}

/// The setting that gives at least `total` newtons: from the calibration, else from the
/// published range read as linear, else none (with a note saying what is missing).
fn force_setting(
    p: &Profile,
    calibration: Option<&Calibration>,
    total: f64,
    notes: &mut Vec<String>,
) -> Option<ForceSetting> {
    let Setting {
        name,
        range,
        published_n: published,
    } = p.setting?;
    let (points, curve, calibrated) = match (calibration, published) {
        (Some(c), _) => (c.points.clone(), c.source.clone(), true),
        (None, Some(n)) => (
            vec![[range[0], n[0]], [range[1], n[1]]],
            format!(
                "the maker's range {:.0}–{:.0} N read as linear over {name} {:.0}–{:.0}",
                n[0], n[1], range[0], range[1]
            ),
            false,
        ),
        (None, None) => {
            notes.push(format!(
                "the {} publishes no {name}→newton curve: measure one (a force gauge between the \
                 pads at a few settings) and pass --calibration FILE; until then no {name} is \
                 given",
                p.name
            ));
            return None;
        }
    };
    if !calibrated {
        notes.push(format!(
            "{name} from {curve}: not measured on your gripper (pass --calibration FILE)"
        ));
    }
    let raw = setting_for(&points, total)?;
    let value = raw.ceil().clamp(range[0], range[1]);
    Some(ForceSetting {
        name: name.to_owned(),
        value,
        range,
        gives_n: newtons_at(&points, value),
        curve,
        calibrated,
    })
}

/// The arm's payload after pickup: the object at its centroid, grasped from above with the
/// pads' centre [`PAD_DEPTH_M`] below its top, plus the gripper when its load is published.
fn payload(
    p: &Profile,
    object: &GraspObject,
    kind: GripperKind,
    notes: &mut Vec<String>,
) -> Option<Payload> {
    let h = object.height_m?;
    let below_tcp_mm = (h / 2.0 - PAD_DEPTH_M.min(h / 2.0)) * 1000.0;
    let m = object.mass_kg;
    let (mass, cog_z) = match p.tool {
        Some((mg, zg, tcp)) => {
            let zo = tcp + below_tcp_mm;
            (mg + m, (mg * zg + m * zo) / (mg + m))
        }
        None => {
            notes.push(format!(
                "the payload is the object alone, its centre of gravity from the TCP: add the \
                 {}'s own load and TCP offset",
                p.name
            ));
            (m, below_tcp_mm)
        }
    };
    let cog = [0.0, 0.0, (cog_z * 10.0).round() / 10.0];
    let command = match kind {
        GripperKind::Generic => format!(
            "payload {mass:.3} kg, centre of gravity [0, 0, {:.1}] mm from the TCP",
            cog[2]
        ),
        _ => format!("arm.set_tcp_load({mass:.3}, [0, 0, {:.1}])", cog[2]),
    };
    Some(Payload {
        mass_kg: mass,
        center_of_gravity_mm: cog,
        command,
    })
}

fn commands(
    kind: GripperKind,
    close_to: Option<f64>,
    setting: Option<&ForceSetting>,
    total: f64,
    payload: &Option<Payload>,
) -> Vec<String> {
    let mm = close_to.map(|c| c * 1000.0);
    let mut out = Vec::new();
    match kind {
        GripperKind::Xarm => {
            out.push("arm.set_gripper_mode(0)".into());
            out.push("arm.set_gripper_enable(True)".into());
            out.push("arm.set_gripper_speed(2000)".into());
            out.push("arm.set_gripper_position(850, wait=True)  # open".into());
            if let Some(mm) = mm {
                // 850 units over 85 mm: 10 units per millimetre of opening.
                out.push(format!(
                    "arm.set_gripper_position({:.0}, wait=True)  # close to {mm:.1} mm; the motor's current limit sets the force",
                    (mm * 10.0).clamp(0.0, 850.0).floor()
                ));
            }
        }
        GripperKind::XarmG2 => {
            out.push("arm.set_gripper_enable(True)".into());
            let pos = mm.map(|v| format!("{:.1}", v.clamp(0.0, 84.0)));
            let force = setting.map(|s| format!(", force={:.0}", s.value));
            out.push(format!(
                "arm.set_gripper_g2_position({}, speed=100{}, wait=True)",
                pos.as_deref().unwrap_or("<opening mm>"),
                force.unwrap_or_default()
            ));
        }
        GripperKind::XarmBio => {
            out.push("arm.set_bio_gripper_enable(True)".into());
            let pos = mm.map(|v| format!("{:.1}", v.clamp(71.0, 150.0)));
            let force = setting.map(|s| format!(", force={:.0}", s.value));
            out.push(format!(
                "arm.set_bio_gripper_g2_position({}, speed=2000{}, wait=True)",
                pos.as_deref().unwrap_or("<opening mm>"),
                force.unwrap_or_default()
            ));
        }
        GripperKind::Robotiq2f85 => {
            out.push("arm.robotiq_reset()".into());
            out.push("arm.robotiq_set_activate(True)".into());
            // Position register: 0 is open (85 mm), 255 closed; linear in between.
            let pos = mm.map(|v| (255.0 * (1.0 - v / 85.0)).clamp(0.0, 255.0).round());
            let force = setting.map(|s| s.value).unwrap_or(255.0);
            out.push(format!(
                "arm.robotiq_set_position({}, speed=128, force={force:.0}, wait=True)  # registers rPR, rSP, rFR",
                pos.map(|p| format!("{p:.0}")).as_deref().unwrap_or("255")
            ));
        }
        GripperKind::Generic => {
            if let Some(mm) = mm {
                out.push(format!("close to {mm:.1} mm"));
            }
            out.push(format!(
                "hold {total:.1} N in total ({:.1} N per pad)",
                total / 2.0
            ));
        }
    }
    if let Some(p) = payload {
        out.push(p.command.clone());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn object(kg: f64) -> GraspObject {
        GraspObject {
            mass_kg: kg,
            mass_source: "--mass-kg".into(),
            label: None,
            material: None,
            width_m: Some(0.06),
            height_m: Some(0.10),
        }
    }

    fn settings(gripper: GripperKind) -> GraspSettings {
        GraspSettings {
            gripper,
            mu: Some(0.5),
            ..GraspSettings::default()
        }
    }

    #[test]
    fn half_a_kilo_needs_23_6_newtons() {
        // 0.5 kg × (9.80665 + 2) m/s² × 2 / 0.5 = 23.6133 N in total, 11.8067 N per pad.
        let p = plan(&object(0.5), &settings(GripperKind::Generic));
        assert!(
            (p.force_total_n - 23.6133).abs() < 1e-3,
            "{}",
            p.force_total_n
        );
        assert!((p.force_per_contact_n - 11.8067).abs() < 1e-3);
        assert_eq!(p.mu_source, "--mu");
        assert_eq!(p.feasible, None, "a generic gripper's limit is not known");
    }

    #[test]
    fn the_stock_xarm_gripper_refuses_a_kilo() {
        // 1 kg: 1 × 11.80665 × 2 / 0.5 = 47.2 N > 30 N.
        let p = plan(&object(1.0), &settings(GripperKind::Xarm));
        assert!((p.force_total_n - 47.2266).abs() < 1e-3);
        assert_eq!(p.feasible, Some(false));
        assert!(
            p.notes.iter().any(|n| n.contains("cannot hold")),
            "{:?}",
            p.notes
        );
        // Half a kilo fits (23.6 N), and the gripper closes to 60 − 5 = 55 mm: 550 units.
        let p = plan(&object(0.5), &settings(GripperKind::Xarm));
        assert_eq!(p.feasible, Some(true));
        assert!(
            p.commands
                .iter()
                .any(|c| c.starts_with("arm.set_gripper_position(550,")),
            "{:?}",
            p.commands
        );
        // Payload: 0.82 kg at 48 mm and 0.5 kg at 172 + (50 − 15) = 207 mm:
        // (0.82 × 48 + 0.5 × 207) / 1.32 = 108.2 mm.
        let pay = p.payload.unwrap();
        assert!((pay.mass_kg - 1.32).abs() < 1e-9);
        assert!(
            (pay.center_of_gravity_mm[2] - 108.2).abs() < 0.05,
            "{pay:?}"
        );
        assert_eq!(pay.command, "arm.set_tcp_load(1.320, [0, 0, 108.2])");
    }

    #[test]
    fn a_calibration_is_inverted_and_a_non_monotone_one_refused() {
        let c = parse_calibration("g2.csv", "level,newtons\n1,2\n50,20\n100,30\n").unwrap();
        // 23.6133 N lies between (50, 20) and (100, 30): 50 + 3.6133 × 50 / 10 = 68.07 → 69.
        let s = GraspSettings {
            calibration: Some(c.clone()),
            ..settings(GripperKind::XarmG2)
        };
        let p = plan(&object(0.5), &s);
        let f = p.force_setting.clone().unwrap();
        assert_eq!(f.value, 69.0);
        assert!((f.gives_n - 23.8).abs() < 1e-9, "{f:?}");
        assert!(f.calibrated);
        assert_eq!(p.feasible, Some(true));
        assert!(
            p.commands.iter().any(|c| c.contains("force=69")),
            "{:?}",
            p.commands
        );
        assert!((newtons_at(&c.points, 25.5) - 11.0).abs() < 1e-9);
        // Above the curve's top: refused.
        let p = plan(&object(1.0), &s);
        assert_eq!(p.feasible, Some(false));
        assert!(p.force_setting.is_none());
        let e = parse_calibration("bad.csv", "1,2\n50,20\n60,19\n").unwrap_err();
        assert!(
            matches!(
                e,
                CalibrationError::NotMonotone {
                    before: [50.0, 20.0],
                    ..
                }
            ),
            "{e}"
        );
        let text = e.to_string();
        assert!(
            text.starts_with("bad.csv: not monotone") && text.contains("[50.0, 20.0]"),
            "{text}"
        );
        let e = parse_calibration("bad.json", "[[1, 2], [1, 3]]").unwrap_err();
        assert!(matches!(e, CalibrationError::NotMonotone { .. }), "{e}");
        assert!(parse_calibration("one.csv", "1,2\n").is_err());
        assert!(parse_calibration("text.csv", "1,2\nfoo,bar\n").is_err());
    }

    #[test]
    fn without_a_calibration_the_g2_gives_no_level_and_robotiq_reads_its_range() {
        let p = plan(&object(0.5), &settings(GripperKind::XarmG2));
        assert!(p.force_setting.is_none());
        assert!(p.notes.iter().any(|n| n.contains("--calibration")));
        assert!(p.commands.iter().all(|c| !c.contains("force=")));
        // Robotiq: 20 N at 0, 235 N at 255: 23.6133 N → (3.6133 / 215) × 255 = 4.29 → 5.
        let p = plan(&object(0.5), &settings(GripperKind::Robotiq2f85));
        let f = p.force_setting.unwrap();
        assert_eq!(f.value, 5.0);
        assert!(!f.calibrated);
        // Closing to 55 mm: 255 × (1 − 55/85) = 90 → 90.
        assert!(
            p.commands
                .iter()
                .any(|c| c.contains("robotiq_set_position(90,")),
            "{:?}",
            p.commands
        );
    }

    #[test]
    fn the_surface_sets_mu_and_the_bio_gripper_needs_a_wide_object() {
        let mut o = object(0.3);
        o.material = Some("glass".into());
        let p = plan(
            &o,
            &GraspSettings {
                gripper: GripperKind::XarmBio,
                ..GraspSettings::default()
            },
        );
        assert_eq!(p.mu, 0.4);
        assert!(p.mu_source.contains("glass"));
        assert_eq!(p.feasible, Some(false), "60 mm is narrower than its 71 mm");
    }
}
