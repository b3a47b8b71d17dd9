//! Stage 5 (`geometry` backend): the mass from the fused envelope and what the label says
//! the object is.
//!
//! A label is read as container + contents + material ([`read_label`]): "sugar box" is a
//! paperboard box full of sugar, "soup can" a steel can of soup, "bleach cleanser bottle" a
//! plastic bottle of liquid, "plastic bowl" a thin plastic shell. Words such as empty, full,
//! plastic, glass, ceramic, wooden and metal override the defaults; food and household
//! products are filled by default. Then:
//! - a container: its walls (outer surface × wall thickness × wall density) plus its contents
//!   (the inner volume × fill × the contents' bulk density);
//! - a vessel (bowl, cup, mug, plate, vase) or an empty container: its walls alone, open at
//!   the top where it is open;
//! - anything else: the envelope × a density prior of the table below ([`PRIORS`]): the
//!   material's density times a fill factor, the best match the key of most words that all
//!   appear in order in the label (between as many, the one first in the label: in "foam
//!   brick" the modifier names the material, the head noun the shape).
//!
//! An unknown label gets a generic prior, a wide interval and a warning. No value here is
//! derived from the masses of a benchmark object set.
//!
//! Sources: material densities are handbook values (Engineering ToolBox, "Densities of
//! Solids" and "Density of Selected Solids"; wood from the USDA Wood Handbook, FPL-GTR-282,
//! table 5-3a; produce from published measurements that apples float and potatoes sink in
//! water). Fill factors of the table are computed in each entry's comment from a typical
//! product's mass and envelope dimensions (manufacturer specifications or regulation sizes
//! where they exist: ITTF ball 2.7 g/40 mm, ITF tennis ball 57 g/6.7 cm, USGA golf ball
//! 45.9 g/42.7 mm, LEGO 2x4 brick 2.3 g). Wall thicknesses and contents' bulk densities are
//! cited at [`CONTAINERS`], [`WALLS`] and [`CONTENTS`].

use super::fuse::{single_view_shapes, FuseFrame};
use super::words::words;
use crate::contracts::{Fused, MassEstimate, Warning, WarningCode, WarningStage, Warnings};

mod priors;
pub use priors::*;

/// What a label says the object is.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Reading {
    pub container: Option<Container>,
    pub contents: Option<Contents>,
    /// A wall material the label names ("plastic", "glass").
    pub material: Option<Wall>,
    /// An open vessel ("bowl", "mug").
    pub vessel: Option<&'static str>,
    pub empty: bool,
    pub full: bool,
    /// The vessel holds the contents, served in it ("cup of coffee", "bowl of soup").
    pub served: bool,
}

impl Reading {
    /// The vessel weighed as one: an empty vessel, or one the contents are served in; one
    /// sold with its contents is weighed as their container ("pudding cup": a tub of
    /// pudding).
    pub fn weighed_vessel(&self) -> Option<&'static str> {
        self.vessel
            .filter(|_| self.contents.is_none() || self.empty || self.served)
    }
}

/// Reads a label as container + contents + material.
pub fn read_label(label: &str) -> Reading {
    let ws = words(label);
    let has = |list: &[&str]| ws.iter().any(|w| names(list, w));
    let mut r = Reading {
        empty: has(&["empty"]),
        full: has(&["full", "filled"]),
        ..Reading::default()
    };
    let compound = compounds(&ws);
    // The last container word is the head noun ("sugar box", "box of sugar" both name a box).
    for (i, w) in ws.iter().enumerate() {
        if compound[i] {
            continue;
        }
        if let Some(c) = container_of(w) {
            r.container = Some(*c);
        }
        if let Some(c) = contents_of(w) {
            r.contents.get_or_insert(*c);
        }
        // A material right before a cleaner is what the cleaner is for ("glass cleaner",
        // "stainless steel cleaner"), not what its bottle is made of.
        let cleans = ws[i + 1..]
            .iter()
            .find(|w| wall_of(w).is_none())
            .and_then(contents_of)
            .is_some_and(|c| c.name == "household liquid");
        if let Some(m) = wall_of(w).filter(|_| !cleans) {
            // "tin" names a can; its material is steel either way.
            r.material.get_or_insert(*m);
        }
        if let Some(v) = VESSELS.iter().find(|v| **v == w) {
            r.vessel = Some(v);
        }
    }
    // A spray in a can is an aerosol, its product and a liquefied propellant ("spray can",
    // "can of spray paint"), not a can brimful of liquid, and so is a spray of a kind sold in
    // aerosol cans named without its container ("spray paint", "deodorant spray"); a spray
    // bottle's pump holds liquid.
    let can = |c: &Container| c.name == "can";
    let aerosol_kind = ws.iter().any(|w| AEROSOL_SPRAYS.contains(&w.as_str()));
    if ws.iter().any(|w| w == "spray")
        && (r.container.is_some_and(|c| can(&c)) || (r.container.is_none() && aerosol_kind))
    {
        r.container = CONTAINERS.iter().find(|c| can(c)).copied();
        r.contents = CONTENTS.iter().find(|c| c.name == AEROSOL).copied();
    }
    // English compounds are right-headed: a vessel named last, with no "of", is what the
    // thing is, and a contents word before it says what the vessel is for, not what fills
    // it ("coffee mug", "soup bowl", "water glass": an empty mug, bowl or glass). A dessert
    // or a yogurt is sold in its cup ("pudding cup", below; "yogurt cup").
    let of = ws.iter().any(|w| w == "of");
    let last = ws.last().map(String::as_str);
    let drinking_glass = matches!(last, Some("glass" | "tumbler"));
    let vessel_head = last.is_some_and(|w| VESSELS.contains(&w)) || drinking_glass;
    let dessert_mix = |c: Option<Contents>| c.is_some_and(|c| c.name == "dessert mix");
    if vessel_head && !of && !r.full && !sold_in_its_cup(r.contents) && r.container.is_none() {
        r.contents = None;
    }
    // A thing of its own named last is what the label names, and the contents before it say
    // what it is for or soaked in: "bleach wipes" are wipes, not a bottle of bleach. (A
    // container named last is the container: `r.container` is then set.)
    let thing_head = ws.last().is_some_and(|h| {
        contents_of(h).is_none()
            && PRIORS
                .iter()
                .any(|p| p.keys.iter().any(|k| words(k) == [h.as_str()]))
    });
    if thing_head && !of && r.container.is_none() && r.vessel.is_none() {
        r.contents = None;
    }
    // "glass" as the head noun is a drinking glass, a vessel ("glass" before another noun
    // is that thing's material: "glass jar", "glasses case").
    if r.vessel.is_none() && r.container.is_none() && r.contents.is_none() && drinking_glass {
        r.vessel = Some("glass");
    }
    // A contents word that is also a thing of its own ("tomatoes", "soap") names that thing
    // when the label names no container and no other contents: a tomato, a bar of soap, not
    // a can of tomatoes or a bottle of liquid soap.
    // (A prior that names the packaged product, "box of crackers", is the contents' own.)
    let packaged = |p: &Prior| {
        p.keys.iter().any(|k| {
            words(k)
                .iter()
                .any(|kw| CONTAINERS.iter().any(|c| c.words.iter().any(|cw| cw == kw)))
        })
    };
    let things_alone = ws.iter().all(|w| {
        contents_of(w).is_none()
            || PRIORS
                .iter()
                .any(|p| !packaged(p) && p.keys.iter().any(|k| words(k) == [w.clone()]))
    });
    if r.container.is_none() && !r.empty && things_alone && r.vessel.is_none() {
        r.contents = None;
    }
    // A dessert in a cup, a tub or a jar is made up; in a box or a bag, a dry mix.
    let dry = |k: &Container| k.name == "box" || k.name == "bag";
    if dessert_mix(r.contents) && (r.vessel.is_some() || r.container.is_some_and(|k| !dry(&k))) {
        r.contents = Some(PREPARED_DESSERT);
    }
    serve(&mut r, &ws);
    if r.container.is_none() && !r.empty && !r.served {
        if let Some(c) = r.contents {
            r.container = CONTAINERS
                .iter()
                .find(|k| k.name == c.usual || k.words.contains(&c.usual))
                .copied();
        }
    }
    r
}

/// What comes sprayed from an aerosol can ("spray paint", "hair spray", "bug spray").
const AEROSOL_SPRAYS: &[&str] = &[
    "paint",
    "hair",
    "hairspray",
    "deodorant",
    "antiperspirant",
    "body",
    "insect",
    "bug",
    "cooking",
    "sunscreen",
];

/// The table entry a label word names, in each table (a key's first word).
fn container_of(w: &String) -> Option<&'static Container> {
    CONTAINERS.iter().find(|c| names(c.words, w))
}

fn contents_of(w: &String) -> Option<&'static Contents> {
    CONTENTS.iter().find(|c| names(c.words, w))
}

fn wall_of(w: &String) -> Option<&'static Wall> {
    WALLS.iter().find(|m| names(m.words, w))
}

/// Whether a key of `keys` starts with the word `w`.
fn names(keys: &[&str], w: &String) -> bool {
    keys.iter().any(|k| words(k)[0] == *w)
}

/// Contents sold in their own cup, weighed as a tub of them: a dessert (a mix before it is
/// known to be made up) or a yogurt ("pudding cup", "yogurt cup").
fn sold_in_its_cup(c: Option<Contents>) -> bool {
    c.is_some_and(|c| matches!(c.name, "dessert mix" | "prepared dessert" | "yogurt"))
}

/// Which of the label's words `ws` belong to a run that is a key of its own in the table,
/// none of its words a container, a vessel or a material: such a run names one thing ("ice
/// cream", "butter knife", "rice cooker") and its words say nothing of contents, as an
/// English compound names its head, not what it is for or made with. ("water bottle" and
/// "paper towel" keep their reading: a bottle of water, paper.)
fn compounds(ws: &[String]) -> Vec<bool> {
    let named = |w: &String| {
        container_of(w).is_some() || wall_of(w).is_some() || VESSELS.contains(&w.as_str())
    };
    let mut compound = vec![false; ws.len()];
    for key in PRIORS.iter().flat_map(|p| p.keys) {
        let kw = words(key);
        if kw.len() < 2 || kw.iter().any(named) {
            continue;
        }
        for (at, run) in ws.windows(kw.len()).enumerate() {
            if run == kw.as_slice() {
                compound[at..at + kw.len()].fill(true);
            }
        }
    }
    compound
}

/// A vessel "of" contents, no container named, holds them as served: a cup of coffee is the
/// drink in the cup (not ground coffee in its can), a bowl of soup the soup in the bowl. (A
/// dessert or a yogurt is sold in its cup, a tub.) "glass of water": a drinking glass
/// holding it (a material word names no vessel). `ws` are the label's words.
fn serve(r: &mut Reading, ws: &[String]) {
    let of = ws.iter().any(|w| w == "of");
    let glass_of = ws
        .windows(2)
        .any(|p| matches!(p[0].as_str(), "glass" | "tumbler") && p[1] == "of");
    if glass_of && r.vessel.is_none() && r.container.is_none() && r.contents.is_some() {
        r.vessel = Some("glass");
    }
    if r.vessel.is_some() && r.container.is_none() && of && !r.empty && !sold_in_its_cup(r.contents)
    {
        if let Some(c) = r.contents {
            r.served = true;
            if c.name == "ground coffee" {
                r.contents = Some(BREWED);
            }
        }
    }
}

/// The outer surface's material a label implies ("sugar box" → paperboard, "mug" →
/// ceramic), the same choice the mass model makes; None when the label names none.
pub fn surface_material(label: &str) -> Option<&'static str> {
    let r = read_label(label);
    if let Some(m) = r.material {
        return Some(m.name);
    }
    default_wall(r.weighed_vessel(), r.container).map(|w| w.name)
}

/// The wall a vessel or a container has when the label names no material.
fn default_wall(vessel: Option<&str>, container: Option<Container>) -> Option<Wall> {
    match (vessel, container) {
        (Some("glass"), _) => Some(wall("glass")),
        // Buckets and serving pitchers are mostly moulded plastic (polypropylene, HDPE);
        // mugs, cups, bowls, plates, dishes, vases and pots are taken as ceramic.
        (Some("bucket" | "pitcher"), _) => Some(wall("plastic")),
        (Some(_), _) => Some(wall("ceramic")),
        (None, Some(c)) => Some(wall(c.wall)),
        (None, None) => None,
    }
}

/// An envelope to estimate from: its volume, outer surface and height.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    pub volume_m3: f64,
    pub surface_m2: f64,
    pub height_m: f64,
}

/// The mass of a container or vessel the label describes, or None when the label names
/// neither (the table's priors apply).
fn walls_and_contents(label: &str, env: &Envelope) -> Option<MassEstimate> {
    let r = read_label(label);
    let vessel = r.weighed_vessel();
    if vessel.is_none() && (r.container.is_none() || (r.contents.is_none() && !r.empty)) {
        // Neither a vessel nor a container whose contents are known: the table's priors
        // ("box", "bottle", "can" of unknown contents) apply.
        return None;
    }
    let material = match r.material {
        Some(m) => m,
        None => default_wall(vessel, r.container)?,
    };
    let (thickness, open_top) = match vessel {
        Some(_) => (material.vessel_m, true),
        None => (material.container_m, false),
    };
    let top = if open_top {
        env.volume_m3 / env.height_m.max(1e-6)
    } else {
        0.0
    };
    let wall_volume = ((env.surface_m2 - top).max(0.0) * thickness).min(env.volume_m3);
    let wall_kg = wall_volume * material.density_kg_m3;
    let filled = (vessel.is_none() || r.served) && !r.empty;
    let contents = r.contents.filter(|_| filled);
    let fill = match (contents, r.container) {
        (Some(_), _) if r.full => 1.0,
        (Some(_), Some(c)) => c.fill,
        (Some(_), None) if r.served => SERVED_FILL,
        (Some(_), _) => 1.0,
        _ => 0.0,
    };
    let (rho, contents_kg) = match contents {
        Some(c) => (
            c.density_kg_m3,
            (env.volume_m3 - wall_volume) * fill * c.density_kg_m3,
        ),
        None => (0.0, 0.0),
    };
    let mass = wall_kg + contents_kg;
    let spread = contents.map(|c| c.spread).unwrap_or(1.3);
    let what = match (contents, vessel, r.container) {
        // "brewed coffee in a ceramic cup (5.0 mm walls)", "water in a glass (3.0 mm walls)".
        (Some(c), Some(v), None) if v == material.name => {
            format!("{} in a {v} ({:.1} mm walls)", c.name, thickness * 1000.0)
        }
        (Some(c), Some(v), None) => format!(
            "{} in a {} {v} ({:.1} mm walls)",
            c.name,
            material.name,
            thickness * 1000.0
        ),
        (Some(c), _, Some(k)) => format!(
            "{} in a {} {} ({:.1} mm walls)",
            c.name,
            material.name,
            k.name,
            thickness * 1000.0
        ),
        // "a glass (3.0 mm walls)", not "a glass glass".
        (None, Some(v), _) if v == material.name => {
            format!("a {v} ({:.1} mm walls)", thickness * 1000.0)
        }
        (None, Some(v), _) => format!(
            "a {} {v} ({:.1} mm walls)",
            material.name,
            thickness * 1000.0
        ),
        (_, _, Some(k)) => format!(
            "an empty {} {} ({:.1} mm walls)",
            material.name,
            k.name,
            thickness * 1000.0
        ),
        _ => material.name.to_owned(),
    };
    let spread = (spread.ln().powi(2) + 1.2f64.ln().powi(2) + VOLUME_SPREAD.ln().powi(2))
        .sqrt()
        .exp();
    Some(MassEstimate {
        mass_kg: mass,
        interval_kg: [mass / spread, mass * spread],
        volume_m3: env.volume_m3,
        material: what,
        density_kg_m3: if contents.is_some() {
            rho
        } else {
            material.density_kg_m3
        },
        fill: if contents.is_some() {
            fill
        } else {
            wall_volume / env.volume_m3.max(1e-12)
        },
        effective_density_kg_m3: mass / env.volume_m3.max(1e-12),
        // What the label was read as, in the words that matched.
        prior_key: Some(match (contents, vessel, r.container) {
            (Some(c), Some(v), None) => format!("{v} of {}", c.words[0]),
            (Some(c), _, Some(k)) => format!("{} of {}", k.name, c.words[0]),
            (None, Some(v), _) if v == material.name => v.to_owned(),
            (None, Some(v), _) => format!("{} {v}", material.name),
            (_, _, Some(k)) => format!("empty {}", k.name),
            _ => material.name.to_owned(),
        }),
        label: Some(label.to_owned()),
    })
}

/// The prior for a label, and the key that matched (None: generic). The key of most words
/// wins; between keys of as many words, the one that comes first in the label: a modifier
/// names what the thing is made of or what kind of thing it is ("foam brick", "toy brick",
/// "foam ball"), the head noun only its shape. A wall material's word comes before all
/// ("wooden box"), then a container's word whatever stands before it (an "egg carton" is a
/// carton), unless "of" follows it. What follows "of" is read first ("a bowl of cherries" as
/// "cherries bowl", "a bag of apples" as apples). Then the longer key.
pub fn prior_for(label: &str) -> (Prior, Option<&'static str>) {
    let lw = words(label);
    let of = lw.iter().position(|w| w == "of");
    let names = |list: &[&str], kw: &[String]| list.iter().any(|k| words(k) == kw);
    let container = |kw: &[String]| CONTAINERS.iter().any(|c| names(c.words, kw));
    let rank = |at: usize, kw: &[String]| match of {
        _ if WALLS.iter().any(|w| names(w.words, kw)) => 0,
        // A container before "of" holds what follows, which the prior weighs ("bag of
        // apples": apples).
        Some(k) if at < k && container(kw) => 2 + at + lw.len() - k,
        _ if container(kw) => 1,
        Some(k) if at > k => 1 + at - k,
        Some(k) => 2 + at + lw.len() - k,
        None => 2 + at,
    };
    // (words, earlier in the label, key length), the prior, the key.
    type Match = (
        (usize, std::cmp::Reverse<usize>, usize),
        &'static Prior,
        &'static str,
    );
    let mut best: Option<Match> = None;
    for p in PRIORS {
        for key in p.keys {
            let kw = words(key);
            if let Some(at) = position_of(&lw, &kw) {
                let score = (kw.len(), std::cmp::Reverse(rank(at, &kw)), key.len());
                if best.is_none_or(|(b, _, _)| score > b) {
                    best = Some((score, p, key));
                }
            }
        }
    }
    match best {
        Some((_, p, key)) => (*p, Some(key)),
        None => (GENERIC, None),
    }
}

/// Where `needle` first appears in `hay` as a run of words.
fn position_of(hay: &[String], needle: &[String]) -> Option<usize> {
    if needle.is_empty() {
        return None;
    }
    hay.windows(needle.len()).position(|w| w == needle)
}

/// The mass of an envelope: a container's walls and contents or a vessel's walls when the
/// label describes one, else the envelope × the label's density prior.
pub fn estimate(label: Option<&str>, env: &Envelope) -> MassEstimate {
    if let Some(e) = label.and_then(|l| walls_and_contents(l, env)) {
        return e;
    }
    let volume_m3 = env.volume_m3;
    let (prior, key) = label.map(prior_for).unwrap_or((GENERIC, None));
    let rho = prior.effective_density();
    let mass = volume_m3 * rho;
    let spread = (prior.spread.ln().powi(2) + VOLUME_SPREAD.ln().powi(2))
        .sqrt()
        .exp();
    MassEstimate {
        mass_kg: mass,
        interval_kg: [mass / spread, mass * spread],
        volume_m3,
        material: prior.material.to_owned(),
        density_kg_m3: prior.density_kg_m3,
        fill: prior.fill,
        effective_density_kg_m3: rho,
        prior_key: key.map(str::to_owned),
        label: label.map(str::to_owned),
    }
}

/// The label's words that no table knows (neither a prior's key, a container, contents, a
/// material nor a vessel), for the warning.
pub fn unknown_words(label: &str) -> Vec<String> {
    let known = |w: &String| {
        let one = |k: &str| words(k).iter().any(|x| x == w);
        PRIORS.iter().any(|p| p.keys.iter().any(|k| one(k)))
            || CONTAINERS.iter().any(|c| c.words.iter().any(|k| one(k)))
            || CONTENTS.iter().any(|c| c.words.iter().any(|k| one(k)))
            || WALLS.iter().any(|c| c.words.iter().any(|k| one(k)))
            || VESSELS.iter().any(|v| one(v))
    };
    let mut out: Vec<String> = words(label).into_iter().filter(|w| !known(w)).collect();
    out.dedup();
    if out.is_empty() {
        out.push(label.to_owned());
    }
    out
}

/// Whether any rule understands the label.
fn understood(label: &str) -> bool {
    let r = read_label(label);
    r.container.is_some() || r.vessel.is_some() || prior_for(label).1.is_some()
}

/// The warning for a label no prior understands (or no label at all).
pub fn label_warning(label: Option<&str>) -> Option<Warning> {
    match label {
        None => Some(Warning::new(
            WarningStage::Mass,
            WarningCode::NoObjectLabel,
            "no object label (--object, or `object` in the capture's metadata): the generic \
             density prior is used",
        )),
        Some(l) if !understood(l) => Some(Warning::new(
            WarningStage::Mass,
            WarningCode::UnknownObjectLabel,
            format!(
                "no density prior matches {l:?} (not understood: {}): the generic prior is used, \
                 with a wide interval",
                unknown_words(l).join(", ")
            ),
        )),
        _ => None,
    }
}

/// The estimate's interval widened by the range of volumes the views allow (a single view's
/// unseen depth): the prior's spread around each end of the range.
pub fn widened(mut e: MassEstimate, f: &Fused) -> MassEstimate {
    if let Some([lo, hi]) = f.volume_range_m3 {
        let v = f.volume_m3.max(1e-12);
        e.interval_kg = [
            e.interval_kg[0] * (lo / v).min(1.0),
            e.interval_kg[1] * (hi / v).max(1.0),
        ];
    }
    e
}

impl Envelope {
    pub fn of(f: &Fused) -> Self {
        Self {
            volume_m3: f.volume_m3,
            surface_m2: f.surface_m2,
            height_m: f.height_m,
        }
    }
}

/// The stage: the geometry backend's estimate from the fused volume; a warning when the
/// label matches no prior.
pub fn stage(
    label: Option<&str>,
    fused: Option<&Fused>,
    warnings: &mut Warnings,
) -> Option<MassEstimate> {
    warnings.extend(label_warning(label));
    fused.map(|f| widened(estimate(label, &Envelope::of(f)), f))
}

/// Each frame's single-view mass (frame number, kg), from that frame alone.
pub fn single_view_masses(
    contributions: &[FuseFrame<'_>],
    label: Option<&str>,
) -> Vec<(usize, f64)> {
    single_view_shapes(contributions, label)
        .into_iter()
        .map(|(frame, f)| (frame, estimate(label, &Envelope::of(&f)).mass_kg))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// "coffee mug" read as a can of ground coffee (0.27 kg for a 0.36 kg mug's envelope),
    /// "soup bowl" as canned soup and "water glass" as a bottle of water: the contents word
    /// before a vessel named last is what the vessel is for.
    #[test]
    fn a_vessel_named_last_is_a_vessel_whatever_it_is_for() {
        let env = Envelope {
            volume_m3: 5e-4,
            surface_m2: 0.04,
            height_m: 0.095,
        };
        for (label, plain) in [
            ("coffee mug", "mug"),
            ("tea cup", "cup"),
            ("soup bowl", "bowl"),
            ("sugar bowl", "bowl"),
            ("water pitcher", "pitcher"),
            ("water glass", "glass"),
        ] {
            let r = read_label(label);
            assert_eq!(r.contents, None, "{label}: {r:?}");
            assert_eq!(r.container, None, "{label}: {r:?}");
            let (got, want) = (estimate(Some(label), &env), estimate(Some(plain), &env));
            assert_eq!(got.mass_kg, want.mass_kg, "{label}: {got:?}");
            assert_eq!(got.prior_key, want.prior_key, "{label}: {got:?}");
        }
        // What a container holds, and what follows "of", stay the contents.
        assert_eq!(
            read_label("tomato soup can").contents.map(|c| c.name),
            Some("canned food")
        );
        assert_eq!(
            read_label("bowl of soup").contents.map(|c| c.name),
            Some("canned food")
        );
        assert_eq!(
            read_label("sugar box").contents.map(|c| c.name),
            Some("granulated sugar")
        );
        // "glass" before another noun is that thing's material, not a drinking glass.
        assert_eq!(read_label("glass jar").vessel, None);
    }

    /// A pitcher or a bucket named without a material was a ceramic vessel with 5 mm walls:
    /// a 2 L pitcher's envelope (13 x 13 x 20 cm) about 1.4 kg, where the table's own pitcher
    /// prior has a 2 L plastic pitcher at 0.3 kg.
    #[test]
    fn a_pitcher_or_a_bucket_named_without_a_material_is_plastic() {
        let (w, h) = (0.13, 0.2);
        let env = Envelope {
            volume_m3: w * w * h,
            surface_m2: 2.0 * w * w + 4.0 * w * h,
            height_m: h,
        };
        for label in ["pitcher", "water pitcher", "bucket"] {
            let e = estimate(Some(label), &env);
            assert!(
                e.material.starts_with("a plastic"),
                "{label}: {}",
                e.material
            );
            assert!((0.15..0.4).contains(&e.mass_kg), "{label}: {}", e.mass_kg);
        }
        let e = estimate(Some("ceramic pitcher"), &env);
        assert!(e.material.starts_with("a ceramic"), "{}", e.material);
        // The grasp's surface material makes the same choice.
        assert_eq!(surface_material("pitcher"), Some("plastic"));
        assert_eq!(surface_material("ceramic pitcher"), Some("ceramic"));
    }

    #[test]
    fn a_material_before_a_cleaner_is_what_it_cleans() {
        // Before, "glass cleaner" was a glass bottle with 3 mm walls (1250 kg/m³).
        for label in [
            "glass cleaner",
            "Windex bottle",
            "stainless steel cleaner",
            "wood cleaner spray",
        ] {
            let r = read_label(label);
            assert_eq!(
                r.contents.map(|c| c.name),
                Some("household liquid"),
                "{label}"
            );
            assert_eq!(r.material, None, "{label}");
            assert_eq!(surface_material(label), Some("plastic"), "{label}");
        }
        // A material that is the container's still is.
        assert_eq!(
            read_label("glass jar of honey").material.map(|m| m.name),
            Some("glass")
        );
    }

    #[test]
    fn a_thing_named_last_is_that_thing_not_what_soaks_it() {
        // Before, "bleach wipes" (and "Clorox wipes", now that the brand reads as bleach)
        // was a bottle of bleach.
        for label in ["bleach wipes", "Clorox wipes", "disinfecting wipes"] {
            let r = read_label(label);
            assert_eq!(r.contents, None, "{label}");
            assert_eq!(r.container, None, "{label}");
            assert_eq!(prior_for(label).0.material, "wet wipes", "{label}");
        }
        assert_eq!(
            read_label("Clorox bottle").contents.map(|c| c.name),
            Some("household liquid")
        );
    }

    #[test]
    fn a_compound_in_the_table_names_its_head_not_its_contents() {
        // Before, "rice cooker" was a bag of rice (692 kg/m³), "vacuum cleaner", "ice cream"
        // and "cream cheese" bottles of household liquid (976), "butter knife" butter (911).
        for (label, material) in [
            ("rice cooker", "steel pot in a plastic shell"),
            ("vacuum cleaner", "plastic shell, motor and dust bin"),
            ("ice cream", "ice cream"),
            ("tub of ice cream", "ice cream"),
            ("cream cheese", "cream cheese"),
            ("butter knife", "stainless steel"),
        ] {
            let r = read_label(label);
            assert_eq!(r.contents, None, "{label}");
            assert_eq!(prior_for(label).0.material, material, "{label}");
        }
        // A compound naming a container or a material keeps its reading.
        for (label, contents) in [("water bottle", "water"), ("cereal box", "cereal")] {
            assert_eq!(
                read_label(label).contents.map(|c| c.name),
                Some(contents),
                "{label}"
            );
        }
    }

    #[test]
    fn a_vessel_of_contents_holds_them_as_served() {
        // Before, "cup of coffee" was ground coffee in a steel can (492 kg/m³), "bowl of soup"
        // a can of soup and "glass of water" a glass bottle of water: the contents' usual
        // container, not the vessel named.
        for (label, vessel, contents) in [
            ("cup of coffee", "cup", "brewed coffee"),
            ("mug of coffee", "mug", "brewed coffee"),
            ("bowl of soup", "bowl", "canned food"),
            ("glass of water", "glass", "water"),
        ] {
            let r = read_label(label);
            assert!(r.served, "{label}");
            assert_eq!(r.container, None, "{label}");
            assert_eq!(r.weighed_vessel(), Some(vessel), "{label}");
            assert_eq!(r.contents.map(|c| c.name), Some(contents), "{label}");
        }
        // A 8.5 cm mug 9.5 cm tall: the coffee is the mug's inside, its walls taken out,
        // filled to SERVED_FILL, on top of the empty mug's walls.
        let (r, h) = (0.0425, 0.095);
        let top = std::f64::consts::PI * r * r;
        let env = Envelope {
            volume_m3: top * h,
            surface_m2: 2.0 * top + 2.0 * std::f64::consts::PI * r * h,
            height_m: h,
        };
        let walls = (env.surface_m2 - top) * wall("ceramic").vessel_m;
        let coffee = SERVED_FILL * (env.volume_m3 - walls) * 1000.0;
        let full = estimate(Some("mug of coffee"), &env).mass_kg;
        let empty = estimate(Some("mug"), &env).mass_kg;
        assert!(
            ((full - empty) / coffee - 1.0).abs() < 0.01,
            "{full} {empty} {coffee}"
        );
        // Without "of" the vessel is named for its use, and a dessert or a yogurt is sold
        // in its cup.
        assert!(!read_label("coffee mug").served);
        assert_eq!(read_label("coffee mug").contents, None);
        for label in [
            "cup of pudding",
            "pudding cup",
            "yogurt cup",
            "empty cup of coffee",
        ] {
            assert!(!read_label(label).served, "{label}");
        }
    }

    #[test]
    fn foods_weigh_what_their_composition_does() {
        // 1 / Σ xᵢ/ρᵢ with the component densities of the priors' comment: a check that each
        // food's prior is the density its composition gives, within a percent.
        let rho = |x: [f64; 5]| {
            let components = [998.0, 1320.0, 917.0, 1593.0, 2420.0];
            1.0 / x.iter().zip(components).map(|(x, r)| x / r).sum::<f64>()
        };
        for (label, composition) in [
            ("cheese", [0.37, 0.25, 0.33, 0.013, 0.039]),
            ("cream cheese", [0.53, 0.06, 0.34, 0.05, 0.01]),
            ("chocolate bar", [0.015, 0.076, 0.297, 0.594, 0.015]),
        ] {
            let p = prior_for(label).0;
            let want = rho(composition);
            assert!(
                (p.effective_density() / want - 1.0).abs() < 0.01,
                "{label}: {} for {want:.0}",
                p.effective_density()
            );
        }
        // Yogurt is sold in its cup, as pudding is, and is not a ceramic cup.
        let r = read_label("yogurt cup");
        let yogurt = r.contents.expect("contents");
        assert_eq!(yogurt.name, "yogurt");
        let want = rho([0.88, 0.035, 0.033, 0.047, 0.007]);
        assert!(
            (yogurt.density_kg_m3 / want - 1.0).abs() < 0.01,
            "{want:.0}"
        );
        assert_eq!(surface_material("yogurt cup"), Some("plastic"));
    }

    #[test]
    fn a_backpack_and_a_circuit_board_are_known_things() {
        // The real RealSense D435 capture's backpack on a chair (40 L measured) came out
        // 18 kg at the generic prior, and its circuit board was not understood either.
        let env = Envelope {
            volume_m3: 0.040,
            surface_m2: 0.7,
            height_m: 0.39,
        };
        let pack = estimate(Some("backpack"), &env);
        assert_eq!(prior_for("backpack").1, Some("backpack"));
        assert!(pack.mass_kg > 1.0 && pack.mass_kg < 5.0, "{pack:?}");
        // Its load is unknown: the interval spans an empty pack to a full one.
        assert!(
            pack.interval_kg[0] < 1.0 && pack.interval_kg[1] > 7.0,
            "{pack:?}"
        );
        for label in ["circuit board", "Arduino board", "raspberry pi"] {
            assert_eq!(
                prior_for(label).0.material,
                "FR-4 board and components",
                "{label}"
            );
        }
    }

    #[test]
    fn a_glasses_case_is_no_glass() {
        // Before, "glasses case" read as soda-lime glass (588 kg/m³): the plural singularises
        // to the material's word. Its own key, longer, wins; a glass is still a glass.
        for label in ["glasses case", "eyeglass case", "spectacle case"] {
            assert_eq!(
                prior_for(label).0.material,
                "plastic or metal shell, lined",
                "{label}"
            );
        }
        assert_eq!(read_label("wine glasses").vessel, Some("glass"));
    }

    #[test]
    fn pipe_cleaners_are_no_bottle_of_cleaner() {
        // The development set's shelf holds a pack of chenille stems: "chenille stems" was
        // not understood (the generic 450 kg/m³) and "pipe cleaners" read as a bottle of
        // cleaning liquid (976 kg/m³).
        for label in ["chenille stems", "pipe cleaners", "pack of pipe cleaners"] {
            assert_eq!(label_warning(Some(label)), None, "{label}");
            assert_eq!(read_label(label).contents, None, "{label}");
            let (p, _) = prior_for(label);
            assert_eq!(p.material, "steel wire in polyester pile", "{label}");
            assert!((60.0..150.0).contains(&p.effective_density()), "{p:?}");
        }
    }

    #[test]
    fn a_spray_in_a_can_is_an_aerosol() {
        // A 400 mL aerosol in a 65 x 195 mm can (0.65 L) weighs 0.3-0.45 kg full; read as a
        // can brimful of household liquid it came out 0.72 kg.
        let can = Envelope {
            volume_m3: std::f64::consts::PI * 0.0325f64.powi(2) * 0.195,
            surface_m2: 2.0 * std::f64::consts::PI * 0.0325 * (0.195 + 0.0325),
            height_m: 0.195,
        };
        for label in [
            "spray can",
            "can of spray paint",
            "aerosol can",
            "hairspray",
            "spray paint",
            "deodorant spray",
            "spray deodorant",
            "hair spray",
            "bug spray",
        ] {
            assert_eq!(
                read_label(label).contents.map(|c| c.name),
                Some(AEROSOL),
                "{label}"
            );
            let m = estimate(Some(label), &can).mass_kg;
            assert!((0.3..0.5).contains(&m), "{label}: {m}");
        }
        // A spray bottle's pump holds liquid, and so does a cleaner's trigger; sunscreen
        // named alone is a lotion in its bottle.
        for label in [
            "spray bottle",
            "hair spray bottle",
            "cleaning spray",
            "sunscreen",
        ] {
            assert_eq!(
                read_label(label).contents.map(|c| c.name),
                Some("household liquid"),
                "{label}"
            );
        }
    }

    #[test]
    fn personal_and_desk_things_are_known() {
        for (label, material) in [
            ("deodorant", "wax stick in a plastic case"),
            ("toothbrush", "polypropylene handle and nylon bristles"),
            (
                "electric toothbrush",
                "plastic handle around a motor and battery",
            ),
            ("comb", "plastic"),
            ("hairbrush", "plastic handle and bristles"),
            ("wallet", "leather and cards"),
            ("glue stick", "soap-gel stick in a plastic tube"),
            ("spirit level", "aluminium profile and vials"),
            ("soldering iron", "steel tip, heater and plastic grip"),
            ("globe", "hollow plastic sphere on a stand"),
            ("snow globe", "water in a glass dome on a resin base"),
            ("keys", "brass or nickel silver"),
            ("umbrella", "fabric on a steel frame"),
            ("watch", "steel case and strap"),
            ("desk lamp", "base, arm and shade"),
            ("belt", "leather"),
            ("paint brush", "bristles in a wooden handle"),
            ("lava lamp", "glass bottle of wax and water on a base"),
        ] {
            assert_eq!(label_warning(Some(label)), None, "{label}");
            assert_eq!(prior_for(label).0.material, material, "{label}");
        }
    }

    #[test]
    fn a_baseball_cap_is_no_baseball() {
        // "baseball cap" read as a baseball (690 kg/m³: 3.7 kg for a 5.4 L cap); these others
        // were not understood (the generic 450).
        assert_eq!(prior_for("baseball cap").0.material, "fabric shell");
        assert_eq!(prior_for("baseball").0.material, "cork, yarn and leather");
        for (label, lo, hi) in [
            ("baseball cap", 8.0, 25.0),
            ("pillow", 8.0, 25.0),
            ("blanket", 50.0, 150.0),
            ("magazine", 500.0, 900.0),
            ("die", 1000.0, 1400.0),
            ("monitor", 50.0, 120.0),
            ("croissant", 80.0, 180.0),
            ("sandwich", 150.0, 350.0),
            ("broccoli", 120.0, 300.0),
            ("cabbage", 600.0, 950.0),
            ("watermelon", 900.0, 1050.0),
            ("pineapple", 250.0, 500.0),
            ("coconut", 600.0, 950.0),
        ] {
            assert_eq!(label_warning(Some(label)), None, "{label}");
            let rho = prior_for(label).0.effective_density();
            assert!((lo..hi).contains(&rho), "{label}: {rho}");
        }
    }

    #[test]
    fn a_bag_named_alone_holds_an_unknown_load() {
        // The TUM desk's carrier bag (28 L measured) came out 12.4 kg at the generic prior
        // (3.7-131 kg), and "paper bag" was a ream of paper (800 kg/m³).
        let env = Envelope {
            volume_m3: 0.028,
            surface_m2: 0.6,
            height_m: 0.45,
        };
        for label in [
            "plastic bag",
            "paper bag",
            "shopping bag",
            "handbag",
            "sandwich bag",
        ] {
            assert_eq!(
                prior_for(label).0.material,
                "a bag, its load unknown",
                "{label}"
            );
            let e = estimate(Some(label), &env);
            assert!((1.5..5.0).contains(&e.mass_kg), "{label}: {e:?}");
            // From a few light things to a full grocery bag.
            assert!(e.interval_kg[0] < 1.0 && e.interval_kg[1] > 8.0, "{e:?}");
        }
        // A bag or a box "of" things holds them: the prior weighs what follows ("box of
        // apples" was an empty cardboard box, 45 kg/m³).
        assert_eq!(prior_for("box of apples").1, Some("apple"));
        assert_eq!(prior_for("bag of marbles").1, Some("marble"));
        assert_eq!(prior_for("box of dice").1, Some("dice"));
        // Named contents keep their container's reading: a bag of flour, a box of crackers.
        assert_eq!(
            read_label("bag of flour").contents.map(|c| c.name),
            Some("flour")
        );
    }

    #[test]
    fn a_container_named_without_its_contents_is_not_the_generic_prior() {
        // Before, these read as the generic 450 kg/m³ (a 1.9 L food container came out
        // 0.86 kg on real tabletop frame 5), and "plastic box" as a cardboard box.
        let env = Envelope {
            volume_m3: 1.9e-3,
            surface_m2: 0.1,
            height_m: 0.07,
        };
        for label in [
            "plastic container",
            "food container",
            "Tupperware",
            "plastic box",
        ] {
            let (p, key) = prior_for(label);
            assert_eq!(p.material, "polypropylene, empty", "{label}: {key:?}");
            let m = estimate(Some(label), &env).mass_kg;
            assert!((0.1..0.2).contains(&m), "{label}: {m}");
        }
        // Of unknown contents, as a bottle is: between an empty one and a full one.
        let bottle = prior_for("bottle").0;
        for label in ["container", "tub", "canister"] {
            let p = prior_for(label).0;
            assert_eq!(p.effective_density(), bottle.effective_density(), "{label}");
            assert_eq!(p.spread, bottle.spread, "{label}");
        }
        // What the label says it holds still decides.
        assert_eq!(
            read_label("container of salt").contents.map(|c| c.name),
            Some("salt")
        );
        assert_eq!(prior_for("tin").0, prior_for("can").0);
        assert_eq!(
            prior_for("thermos").0.material,
            "stainless steel double wall"
        );
    }

    #[test]
    fn tissues_are_a_box_of_sheets_and_a_roll_mostly_air() {
        let env = Envelope {
            volume_m3: 0.24 * 0.12 * 0.086,
            surface_m2: 2.0 * (0.24 * 0.12 + 0.24 * 0.086 + 0.12 * 0.086),
            height_m: 0.086,
        };
        for label in ["tissue box", "box of tissues", "Kleenex"] {
            let e = estimate(Some(label), &env);
            // 210 g of tissue and a 40-60 g carton; before, an empty box (0.11 kg) or the
            // generic prior (1.1 kg).
            assert!((0.2..0.35).contains(&e.mass_kg), "{label}: {}", e.mass_kg);
        }
        let roll = Envelope {
            volume_m3: std::f64::consts::PI / 4.0 * 0.11 * 0.11 * 0.114,
            surface_m2: 0.06,
            height_m: 0.114,
        };
        // A toilet roll weighs about 85 g; before, solid paper (0.87 kg).
        let e = estimate(Some("toilet paper roll"), &roll);
        assert!((0.06..0.12).contains(&e.mass_kg), "{}", e.mass_kg);
    }

    /// "spray bottle" was a bottle of unknown contents (200 kg/m³, between an empty and a
    /// full one); what a spray bottle holds is a household liquid (a cleaner, a hair or
    /// plant spray), so it is a bottle of one, as "bleach bottle" is.
    #[test]
    fn a_spray_bottle_holds_a_household_liquid() {
        for label in [
            "spray bottle",
            "glass cleaner spray bottle",
            "bottle of spray",
        ] {
            let r = read_label(label);
            assert_eq!(
                r.contents.map(|c| c.name),
                Some("household liquid"),
                "{label}"
            );
            assert_eq!(r.container.map(|c| c.name), Some("bottle"), "{label}");
        }
    }

    #[test]
    fn plural_labels_find_the_singular_key() {
        // Before, "peaches" read as "peache" and matched nothing.
        assert_eq!(prior_for("peaches").1, Some("peach"));
        assert_eq!(prior_for("a bowl of cherries").1, Some("cherry"));
    }

    #[test]
    fn the_things_robots_pick_up_have_a_prior_of_their_own() {
        for label in [
            "padlock",
            "chain",
            "marbles",
            "dice",
            "racquetball",
            "butter",
            "crayons",
            "rope",
            "t-shirt",
            "socks",
            "peach",
            "pear",
            "plum",
            "strawberry",
            "avocado",
            "carrot",
            "cucumber",
            "dinosaur toy",
            "toy airplane",
            "kitchen timer",
        ] {
            assert!(label_warning(Some(label)).is_none(), "{label}");
            assert!(prior_for(label).1.is_some(), "{label}");
        }
        // Contents in their usual container.
        for label in [
            "toothpaste",
            "body wash",
            "hand cream",
            "mouthwash",
            "shower gel",
        ] {
            assert!(label_warning(Some(label)).is_none(), "{label}");
        }
        // The racquetball's prior gives the regulation ball: 57 mm, about 40 g.
        let (p, _) = prior_for("racquetball");
        let v = 4.0 / 3.0 * std::f64::consts::PI * 0.0285f64.powi(3);
        assert!((p.effective_density() * v / 0.040 - 1.0).abs() < 0.05);
    }

    #[test]
    fn at_least_forty_categories() {
        assert!(PRIORS.len() >= 40, "{}", PRIORS.len());
        for p in PRIORS {
            assert!(p.density_kg_m3 > 0.0 && p.fill > 0.0 && p.fill <= 1.0 && p.spread >= 1.0);
        }
    }

    #[test]
    fn longest_matching_key_wins() {
        assert_eq!(prior_for("box of crackers").1, Some("box of crackers"));
        assert_eq!(prior_for("Cardboard Box").1, Some("cardboard box"));
        assert_eq!(prior_for("ceramic mug").1, Some("ceramic mug"));
        assert_eq!(prior_for("espresso cup").1, Some("espresso cup"));
        assert_eq!(prior_for("two mugs").1, Some("mug"));
        assert_eq!(prior_for("steel ball").0.material, "steel");
        assert_eq!(prior_for("a wooden cylinder").0.material, "wood");
        assert_eq!(prior_for("glass bottle").1, Some("glass bottle"));
        assert_eq!(
            prior_for("Clorox disinfecting wipes").1,
            Some("disinfecting wipes")
        );
        assert_eq!(prior_for("spaceship").1, None);
    }

    #[test]
    fn a_modifier_names_the_material_and_the_head_noun_the_shape() {
        // "brick" alone is fired clay; a foam brick or a toy brick is not.
        assert_eq!(prior_for("brick").0.material, "fired clay");
        assert_eq!(prior_for("foam brick").1, Some("foam"));
        assert_eq!(prior_for("toy ball").1, Some("toy"));
        assert_eq!(prior_for("yellow toy brick").0.material, "ABS");
        assert_eq!(prior_for("yellow foam ball").1, Some("foam"));
        // A key of more words still wins wherever it stands.
        assert_eq!(prior_for("toy lego brick").1, Some("lego brick"));
        // A container's word names the object.
        assert_eq!(prior_for("egg carton").1, Some("carton"));
        // A wall material's word names the material.
        assert_eq!(prior_for("wooden box").0.material, "wood");
    }

    fn cube(volume: f64) -> Envelope {
        let side = volume.cbrt();
        Envelope {
            volume_m3: volume,
            surface_m2: 6.0 * side * side,
            height_m: side,
        }
    }

    fn boxed(l: f64, w: f64, h: f64) -> Envelope {
        Envelope {
            volume_m3: l * w * h,
            surface_m2: 2.0 * (l * w + l * h + w * h),
            height_m: h,
        }
    }

    #[test]
    fn labels_read_as_container_contents_and_material() {
        let r = read_label("sugar box");
        assert_eq!(r.container.unwrap().name, "box");
        assert_eq!(r.contents.unwrap().name, "granulated sugar");
        let r = read_label("bleach cleanser bottle");
        assert_eq!(
            (r.container.unwrap().name, r.contents.unwrap().name),
            ("bottle", "household liquid")
        );
        let r = read_label("soup can");
        assert_eq!(
            (r.container.unwrap().wall, r.contents.unwrap().name),
            ("steel", "canned food")
        );
        let r = read_label("plastic bowl");
        assert_eq!(
            (r.vessel, r.material.unwrap().name),
            (Some("bowl"), "plastic")
        );
        // Contents alone bring their usual container.
        assert_eq!(read_label("mustard").container.unwrap().name, "bottle");
        assert!(read_label("empty sugar box").empty);
        assert_eq!(read_label("box of crackers").container.unwrap().name, "box");
    }

    #[test]
    fn a_sugar_box_weighs_as_a_box_of_sugar_and_an_empty_one_as_cardboard() {
        let env = boxed(0.09, 0.045, 0.175);
        let full = estimate(Some("sugar box"), &env).mass_kg;
        // 0.71 L × 0.88 × 850 kg/m³ ≈ 0.53 kg of sugar, plus about 25 g of board.
        assert!((0.5..0.6).contains(&full), "{full}");
        let empty = estimate(Some("empty sugar box"), &env).mass_kg;
        assert!((0.015..0.04).contains(&empty), "{empty}");
    }

    #[test]
    fn a_box_of_gelatin_or_pudding_holds_a_dry_mix_not_jam() {
        // A 9 x 7.5 x 3 cm dessert box: before, read as jam (1300 kg/m³), about 0.2 kg; a
        // sugar powder at the box's fill gives about 0.13 kg.
        let env = boxed(0.09, 0.075, 0.03);
        for label in ["gelatin box", "pudding box", "box of jello"] {
            let e = estimate(Some(label), &env);
            assert!(
                e.material.starts_with("dessert mix"),
                "{label}: {}",
                e.material
            );
            assert!((0.1..0.16).contains(&e.mass_kg), "{label}: {}", e.mass_kg);
        }
        // Made up, in a cup or a jar, it is a sugar solution; jam stays jam.
        let cup = read_label("pudding cup");
        assert_eq!(cup.contents.unwrap().name, "prepared dessert");
        assert_eq!(
            read_label("jar of jelly").contents.unwrap().name,
            "jam or jelly"
        );
    }

    #[test]
    fn a_contents_word_alone_that_names_a_thing_is_that_thing() {
        // Before, "tomato" read as a can of tomatoes (canned food in a steel can) and "soap"
        // as a bottle of liquid soap, though the table knows both as things of their own.
        assert_eq!(read_label("tomato").container, None);
        assert_eq!(prior_for("tomato").1, Some("tomato"));
        assert_eq!(estimate(Some("tomato"), &cube(2e-4)).material, "vegetable");
        assert_eq!(estimate(Some("soap"), &cube(2e-4)).material, "soap");
        // Named with a container or other contents, they are contents again.
        for label in ["can of tomatoes", "tomato soup", "liquid soap", "dish soap"] {
            assert!(read_label(label).container.is_some(), "{label}");
        }
        // A prior that names the packaged product keeps the contents' reading.
        assert_eq!(read_label("crackers").container.unwrap().name, "box");
    }

    #[test]
    fn a_marker_is_a_hollow_barrel_not_solid_plastic() {
        // Before: 1000 kg/m³ at full fill, denser than the polypropylene the barrel is made
        // of. A 13.5 cm marker, 1.9 cm across (38 mL), weighs 10-25 g.
        let l = 0.135;
        let r = 0.0095;
        let env = Envelope {
            volume_m3: std::f64::consts::PI * r * r * l,
            surface_m2: 2.0 * std::f64::consts::PI * r * (r + l),
            height_m: 2.0 * r,
        };
        let m = estimate(Some("marker"), &env).mass_kg;
        assert!((0.01..0.025).contains(&m), "{m}");
    }

    #[test]
    fn materials_override_the_vessels_default() {
        let bowl = Envelope {
            volume_m3: std::f64::consts::PI / 4.0 * 0.15 * 0.15 * 0.07,
            surface_m2: std::f64::consts::PI * (0.075 * 0.075 * 2.0 + 0.15 * 0.07),
            height_m: 0.07,
        };
        let ceramic = estimate(Some("bowl"), &bowl).mass_kg;
        let plastic = estimate(Some("plastic bowl"), &bowl).mass_kg;
        assert!((0.35..0.8).contains(&ceramic), "{ceramic}");
        assert!((0.05..0.15).contains(&plastic), "{plastic}");
        let steel = estimate(Some("soup can"), &boxed(0.066, 0.066, 0.1)).mass_kg;
        assert!((0.35..0.5).contains(&steel), "{steel}");
    }

    #[test]
    fn mass_and_interval() {
        let e = estimate(Some("apple"), &cube(1e-4));
        assert!((e.mass_kg - 0.084).abs() < 1e-9);
        assert!(e.interval_kg[0] < 0.084 && e.interval_kg[1] > 0.084);
        let g = estimate(Some("gizmo"), &cube(1e-4));
        assert!(g.prior_key.is_none());
        assert!(g.interval_kg[1] / g.interval_kg[0] > 8.0);
    }
}
