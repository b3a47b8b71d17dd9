//! Stage 5 (`geometry` backend): mass = enclosed volume × effective density.
//!
//! The effective density of a household object is its material's density times a fill
//! factor: the share of its enclosed volume that is material (a mug is about 28% ceramic, a
//! cracker box about 12% crackers). Priors are keyed by the object label (`--object` or the
//! capture's metadata); the best match is the longest key whose words all appear in order in
//! the label. An unknown label gets a generic prior, a wide interval and a warning.
//!
//! Sources: material densities are handbook values (Engineering ToolBox, "Densities of
//! Solids" and "Density of Selected Solids"; wood from the USDA Wood Handbook, FPL-GTR-282,
//! table 5-3a; produce from published measurements that apples float and potatoes sink in
//! water). Fill factors are computed in each entry's comment from a typical product's mass
//! and envelope dimensions (manufacturer specifications or regulation sizes where they
//! exist: ITTF ball 2.7 g/40 mm, ITF tennis ball 57 g/6.7 cm, USGA golf ball 45.9 g/42.7 mm,
//! LEGO 2x4 brick 2.3 g).

use super::fuse::{single_view_volumes, FuseFrame};
use crate::contracts::{Fused, MassEstimate, Warning, WarningCode, WarningStage, Warnings};

/// A density prior.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prior {
    /// Label words that select this prior ("box of crackers", "mug").
    pub keys: &'static [&'static str],
    pub material: &'static str,
    /// Density of the material itself, kg/m³.
    pub density_kg_m3: f64,
    /// Share of the enclosed volume that is material.
    pub fill: f64,
    /// Multiplicative uncertainty of density × fill (the interval is [m/f, m·f]).
    pub spread: f64,
}

impl Prior {
    pub fn effective_density(&self) -> f64 {
        self.density_kg_m3 * self.fill
    }
}

macro_rules! p {
    ($keys:expr, $mat:expr, $rho:expr, $fill:expr, $spread:expr) => {
        Prior {
            keys: $keys,
            material: $mat,
            density_kg_m3: $rho,
            fill: $fill,
            spread: $spread,
        }
    };
}

/// The priors. Ceramic 2300 (stoneware 2200–2400), soda-lime glass 2500, PET 1380, HDPE 950,
/// PP 905, ABS 1040, aluminium 2700, steel 7850, cast iron 7200, paperboard 700, paraffin 900,
/// natural rubber 1100, granite 2650, clay brick 1900, polyurethane sponge 30: Engineering
/// ToolBox. Wood: USDA Wood Handbook (softwoods 350–550, hardwoods 550–800).
#[rustfmt::skip]
pub const PRIORS: &[Prior] = &[
    // 350 g mug, D 8.5 cm H 9.5 cm plus handle ≈ 0.54 L: 650 kg/m³ → 0.28 of ceramic.
    p!(&["mug", "coffee mug", "ceramic mug"], "ceramic", 2300.0, 0.28, 1.35),
    // 200 g teacup, ≈ 0.35 L envelope: 570 kg/m³.
    p!(&["cup", "teacup", "coffee cup", "tea cup"], "ceramic", 2300.0, 0.25, 1.5),
    // 120 g espresso cup, D 6 cm H 6 cm plus handle ≈ 0.18 L: 670 kg/m³.
    p!(&["espresso cup"], "ceramic", 2300.0, 0.29, 1.4),
    // 225 g tumbler, D 7 cm H 10 cm ≈ 0.38 L: 590 kg/m³.
    p!(&["drinking glass", "glass", "tumbler", "water glass"], "soda-lime glass", 2500.0, 0.235, 1.4),
    // 150 g wine glass, bounding envelope ≈ 0.5 L: 300 kg/m³.
    p!(&["wine glass"], "soda-lime glass", 2500.0, 0.12, 1.6),
    // 12 g disposable cup, D 7.5 cm H 9.5 cm ≈ 0.4 L: 30 kg/m³.
    p!(&["plastic cup", "disposable cup"], "polypropylene", 905.0, 0.033, 1.7),
    // 10 g paper cup, ≈ 0.35 L: 29 kg/m³.
    p!(&["paper cup"], "paperboard", 700.0, 0.041, 1.7),
    // 30 g empty bottle, D 6 cm H 19 cm ≈ 0.5 L: 60 kg/m³.
    p!(&["plastic bottle", "shampoo bottle", "empty bottle", "pet bottle"], "HDPE/PET", 950.0, 0.063, 2.0),
    // 520 g full 500 ml water bottle, ≈ 0.6 L envelope: 870 kg/m³.
    p!(&["water bottle", "bottle of water", "full bottle"], "water", 1000.0, 0.87, 1.3),
    // 200 g empty 330 ml beer bottle, D 6 cm H 23 cm ≈ 0.5 L: 400 kg/m³.
    p!(&["glass bottle", "beer bottle", "wine bottle"], "soda-lime glass", 2500.0, 0.16, 1.6),
    // A bottle of unknown material and contents.
    p!(&["bottle"], "plastic or glass, empty or full", 1000.0, 0.2, 3.0),
    // 345 g full 330 ml can, D 6.6 cm H 11.5 cm ≈ 0.39 L: 880 kg/m³.
    p!(&["soda can", "can of soda", "beer can", "drink can"], "beverage", 1000.0, 0.88, 1.2),
    // 400 g can of soup, D 7.5 cm H 10.5 cm ≈ 0.46 L: 870 kg/m³.
    p!(&["can of soup", "soup can", "canned food", "tin can", "can"], "food in a steel can", 1000.0, 0.87, 1.3),
    // 240 g of cashews in a D 10 cm H 12 cm canister ≈ 0.94 L (filled to 80%): 260 kg/m³.
    p!(&["cashew can", "can of nuts", "nut can", "can of cashews"], "nuts", 520.0, 0.5, 1.5),
    // 75-count wipes canister, 650 g, D 10 cm H 18 cm ≈ 1.4 L: 460 kg/m³.
    p!(&["wipes", "wipes canister", "disinfecting wipes"], "wet wipes", 1000.0, 0.46, 1.5),
    // 300 g shoebox, 33 x 19 x 11 cm ≈ 6.9 L: 43 kg/m³.
    p!(&["box", "cardboard box", "carton", "shoebox"], "cardboard", 690.0, 0.065, 2.0),
    // 250 g box of crackers, 16 x 6 x 21 cm ≈ 2 L: 125 kg/m³; 375 g cereal box 3.6 L: 105.
    p!(&["box of crackers", "cracker box", "cereal box", "box of cereal", "crackers", "cereal"], "packaged dry food", 600.0, 0.19, 1.5),
    // 400 g paperback, 18 x 11 x 3 cm ≈ 0.6 L: 670 kg/m³.
    p!(&["book", "notebook", "paperback"], "paper", 900.0, 0.75, 1.3),
    // Apples float: 0.8–0.9 g/cm³.
    p!(&["apple"], "apple flesh", 840.0, 1.0, 1.2),
    p!(&["orange", "lemon", "lime", "grapefruit"], "citrus", 950.0, 1.0, 1.2),
    p!(&["banana"], "banana", 950.0, 1.0, 1.3),
    // Potatoes sink: about 1.08 g/cm³.
    p!(&["potato"], "potato", 1080.0, 1.0, 1.15),
    p!(&["egg"], "egg", 1030.0, 1.0, 1.1),
    p!(&["tomato", "onion"], "vegetable", 970.0, 1.0, 1.2),
    // Bread: 0.2–0.3 g/cm³.
    p!(&["bread", "loaf"], "bread", 250.0, 1.0, 1.4),
    // ITTF: 2.7 g, 40 mm (33.5 cm³): 81 kg/m³.
    p!(&["ping pong ball", "table tennis ball"], "celluloid shell", 1350.0, 0.06, 1.15),
    // ITF: 57 g, 6.7 cm (157 cm³): 363 kg/m³.
    p!(&["tennis ball"], "rubber shell and felt", 1100.0, 0.33, 1.15),
    // USGA: 45.9 g, 42.7 mm (40.7 cm³): 1130 kg/m³.
    p!(&["golf ball"], "ionomer and rubber", 1130.0, 1.0, 1.1),
    // Solid bouncy balls; many rubber balls are hollow, hence the spread.
    p!(&["rubber ball", "bouncy ball"], "natural rubber", 1100.0, 1.0, 1.6),
    // A ball of unknown kind (mostly hollow toy balls).
    p!(&["ball"], "hollow ball", 1100.0, 0.15, 3.0),
    p!(&["steel ball", "ball bearing", "metal ball"], "steel", 7850.0, 1.0, 1.05),
    p!(&["weight", "dumbbell", "steel weight", "kettlebell"], "cast iron or steel", 7500.0, 1.0, 1.1),
    p!(&["foam", "sponge", "foam cube", "foam block"], "polymer foam", 30.0, 1.0, 1.8),
    p!(&["wood", "wooden", "wooden block", "wooden cube", "wooden cylinder", "pine", "oak", "block of wood"], "wood", 600.0, 1.0, 1.35),
    // LEGO 2x4 brick: 2.3 g, 31.8 x 15.8 x 11.4 mm (5.7 cm³): 400 kg/m³.
    p!(&["lego", "lego brick"], "ABS", 1040.0, 0.39, 1.3),
    // DUPLO 2x4 brick: 6.6 g, 64 x 32 x 24 mm (49 cm³): 135 kg/m³.
    p!(&["duplo", "duplo brick", "toy block", "plastic block"], "ABS", 1040.0, 0.13, 1.5),
    p!(&["stone", "rock", "pebble"], "granite", 2650.0, 1.0, 1.15),
    p!(&["brick"], "fired clay", 1900.0, 1.0, 1.2),
    p!(&["candle"], "paraffin", 900.0, 1.0, 1.15),
    p!(&["soap", "bar of soap", "soap bar"], "soap", 1100.0, 1.0, 1.15),
    // 195 g phone, 14.7 x 7.1 x 0.8 cm (83 cm³): 2350 kg/m³.
    p!(&["phone", "smartphone", "cell phone", "mobile phone"], "electronics", 2350.0, 1.0, 1.2),
    // 100 g remote, ≈ 180 cm³: 550 kg/m³.
    p!(&["remote", "remote control"], "electronics and plastic", 550.0, 1.0, 1.4),
    // 90 g mouse, ≈ 200 cm³: 450 kg/m³.
    p!(&["mouse", "computer mouse"], "electronics and plastic", 450.0, 1.0, 1.4),
    // 250 g stapler, ≈ 300 cm³: 830 kg/m³.
    p!(&["stapler"], "steel and plastic", 830.0, 1.0, 1.4),
    // 80 g scissors, bounding 21 x 8 x 1 cm (168 cm³): 475 kg/m³.
    p!(&["scissors"], "steel and plastic", 7850.0, 0.06, 2.0),
    p!(&["pen", "marker", "pencil"], "plastic and ink", 1000.0, 1.0, 1.4),
    // 100 g roll of tape, D 10 cm H 2.5 cm with its hole filled (196 cm³): 510 kg/m³.
    p!(&["tape", "roll of tape", "tape roll"], "plastic film on cardboard", 1000.0, 0.51, 1.5),
    p!(&["plush", "stuffed animal", "teddy bear", "plush toy"], "fabric and fibre fill", 60.0, 1.0, 1.8),
    // 350 g shoe, ≈ 3 L: 120 kg/m³.
    p!(&["shoe", "sneaker"], "leather, rubber and foam", 120.0, 1.0, 1.6),
    // 400 g bowl, D 15 cm H 7 cm ≈ 1.2 L: 330 kg/m³.
    p!(&["bowl"], "ceramic", 2300.0, 0.14, 1.6),
    // 500 g dinner plate, D 26 cm H 2.5 cm ≈ 1.3 L: 380 kg/m³.
    p!(&["plate"], "ceramic", 2300.0, 0.165, 1.5),
    // 250 g empty jar, ≈ 0.6 L: 420 kg/m³.
    p!(&["jar", "glass jar"], "soda-lime glass", 2500.0, 0.17, 1.6),
    p!(&["vase"], "ceramic or glass", 2400.0, 0.17, 2.0),
    // 40 g spoon, bounding 18 x 4 x 2 cm (144 cm³): 280 kg/m³.
    p!(&["spoon", "fork", "knife", "cutlery"], "stainless steel", 7900.0, 0.035, 2.0),
];

/// The prior for labels no entry matches: the median effective density of the table, with a
/// wide interval.
pub const GENERIC: Prior = Prior {
    keys: &[],
    material: "unknown (generic household prior)",
    density_kg_m3: 450.0,
    fill: 1.0,
    spread: 3.0,
};

/// Relative uncertainty of the measured volume (combined with the prior's spread).
pub const VOLUME_SPREAD: f64 = 1.12;

fn words(s: &str) -> Vec<String> {
    s.to_lowercase()
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(|w| {
            // Plurals: "crackers" stays a key of its own; "mugs" → "mug".
            if w.len() > 3
                && w.ends_with('s')
                && !w.ends_with("ss")
                && w != "scissors"
                && w != "crackers"
            {
                w[..w.len() - 1].to_owned()
            } else {
                w.to_owned()
            }
        })
        .collect()
}

fn contains_seq(hay: &[String], needle: &[String]) -> bool {
    !needle.is_empty() && hay.windows(needle.len()).any(|w| w == needle)
}

/// The prior for a label, and the key that matched (None: generic).
pub fn prior_for(label: &str) -> (Prior, Option<&'static str>) {
    let lw = words(label);
    let mut best: Option<(usize, usize, &Prior, &'static str)> = None;
    for p in PRIORS {
        for key in p.keys {
            let kw = words(key);
            if contains_seq(&lw, &kw) {
                let score = (kw.len(), key.len());
                if best.is_none_or(|(a, b, _, _)| score > (a, b)) {
                    best = Some((score.0, score.1, p, key));
                }
            }
        }
    }
    match best {
        Some((_, _, p, key)) => (*p, Some(key)),
        None => (GENERIC, None),
    }
}

pub fn estimate(label: Option<&str>, volume_m3: f64) -> MassEstimate {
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

/// The warning for a label no prior understands (or no label at all).
pub fn label_warning(label: Option<&str>) -> Option<Warning> {
    match label {
        None => Some(Warning::new(
            WarningStage::Mass,
            WarningCode::NoObjectLabel,
            "no object label (--object, or `object` in the capture's metadata): the generic \
             density prior is used",
        )),
        Some(l) if prior_for(l).1.is_none() => Some(Warning::new(
            WarningStage::Mass,
            WarningCode::UnknownObjectLabel,
            format!(
                "no density prior matches {l:?}: the generic prior is used, with a wide interval"
            ),
        )),
        _ => None,
    }
}

/// The stage: the geometry backend's estimate from the fused volume, and each frame's
/// single-view mass (frame number, kg); a warning when the label matches no prior.
pub fn stage(
    label: Option<&str>,
    fused: Option<&Fused>,
    contributions: &[FuseFrame<'_>],
    warnings: &mut Warnings,
) -> (Option<MassEstimate>, Vec<(usize, f64)>) {
    warnings.extend(label_warning(label));
    let estimate = fused.map(|f| estimate(label, f.volume_m3));
    let singles = single_view_volumes(contributions)
        .into_iter()
        .map(|(frame, volume)| (frame, self::estimate(label, volume).mass_kg))
        .collect();
    (estimate, singles)
}

#[cfg(test)]
mod tests {
    use super::*;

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
    fn mass_and_interval() {
        let e = estimate(Some("apple"), 1e-4);
        assert!((e.mass_kg - 0.084).abs() < 1e-9);
        assert!(e.interval_kg[0] < 0.084 && e.interval_kg[1] > 0.084);
        let g = estimate(Some("gizmo"), 1e-4);
        assert!(g.prior_key.is_none());
        assert!(g.interval_kg[1] / g.interval_kg[0] > 8.0);
    }
}
