//! The words of an object label, each in its singular, as the density priors and the
//! shape classes read them.

/// The label's words, lowercased, each in its singular ([`singular`]), with a brand name read
/// as what it sells ([`BRANDS`]).
pub fn words(s: &str) -> Vec<String> {
    let ws: Vec<String> = s
        .to_lowercase()
        .split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(singular)
        .collect();
    unbrand(ws)
}

/// Brand names of household products that name one kind of thing, and the words for that
/// thing: a "Windex bottle" is a bottle of glass cleaner, "Cheez-It" a box of crackers.
/// Only brands known for one kind of product are listed; where a brand sells another kind
/// too, the label's head noun names it and wins ("Clorox wipes" are wipes: see the label
/// grammar). A brand's words are matched as the label splits them ("Jell-O" → "jell o").
#[rustfmt::skip]
pub const BRANDS: &[(&str, &str)] = &[
    ("windex", "glass cleaner"),
    ("clorox", "bleach"),
    ("soft scrub", "cleanser"),
    ("softscrub", "cleanser"),
    ("lysol", "cleaner"),
    ("cheez it", "crackers"),
    ("cheezit", "crackers"),
    ("saltine", "crackers"),
    ("ritz", "crackers"),
    ("oreo", "cookies"),
    ("jell o", "gelatin"),
    ("jello", "gelatin"),
    ("pringle", "chips"),
    ("master chef", "coffee"),
    ("masterchef", "coffee"),
    ("folger", "coffee"),
    ("maxwell house", "coffee"),
    ("nescafe", "coffee"),
    ("kleenex", "tissues"),
    ("colgate", "toothpaste"),
];

/// The words with each brand's run of words replaced by what it sells.
fn unbrand(ws: Vec<String>) -> Vec<String> {
    let mut out = Vec::with_capacity(ws.len());
    let mut i = 0;
    'words: while i < ws.len() {
        for (brand, what) in BRANDS {
            let b: Vec<&str> = brand.split(' ').collect();
            if ws.len() - i >= b.len() && ws[i..i + b.len()].iter().zip(&b).all(|(w, b)| w == b) {
                out.extend(what.split(' ').map(singular));
                i += b.len();
                continue 'words;
            }
        }
        out.push(ws[i].clone());
        i += 1;
    }
    out
}

/// A word's singular: "mugs" → "mug", "cherries" → "cherry", "peaches" → "peach", "boxes" →
/// "box", "glasses" → "glass", "tomatoes" → "tomato"; "crackers" and "scissors" stay keys of
/// their own, and a word ending in "ss" is not a plural.
pub fn singular(w: &str) -> String {
    if w.len() <= 3 || !w.ends_with('s') || w.ends_with("ss") || w == "scissors" || w == "crackers"
    {
        return w.to_owned();
    }
    if w.len() > 4 && w.ends_with("ies") {
        return format!("{}y", &w[..w.len() - 3]);
    }
    if ["ches", "shes", "sses", "xes", "toes"]
        .iter()
        .any(|e| w.len() > e.len() + 1 && w.ends_with(e))
    {
        return w[..w.len() - 2].to_owned();
    }
    w[..w.len() - 1].to_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plurals_read_as_their_singular() {
        for (plural, one) in [
            ("mugs", "mug"),
            ("cherries", "cherry"),
            ("strawberries", "strawberry"),
            ("peaches", "peach"),
            ("boxes", "box"),
            ("dishes", "dish"),
            ("glasses", "glass"),
            ("tomatoes", "tomato"),
            ("shoes", "shoe"),
            ("glass", "glass"),
            ("crackers", "crackers"),
            ("bus", "bus"),
        ] {
            assert_eq!(singular(plural), one, "{plural}");
        }
        assert_eq!(words("Two Coffee-Mugs"), ["two", "coffee", "mug"]);
    }

    #[test]
    fn a_brand_reads_as_what_it_sells() {
        assert_eq!(words("Windex bottle"), ["glass", "cleaner", "bottle"]);
        assert_eq!(words("Cheez-It box"), ["crackers", "box"]);
        assert_eq!(words("Jell-O box"), ["gelatin", "box"]);
        assert_eq!(words("Master Chef can"), ["coffee", "can"]);
        assert_eq!(words("Pringles"), ["chip"]);
        // A brand's words inside another word are not the brand.
        assert_eq!(words("ritzy mug"), ["ritzy", "mug"]);
        assert_eq!(words("master key"), ["master", "key"]);
    }
}
