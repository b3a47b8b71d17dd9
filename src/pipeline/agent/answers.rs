//! Reading what models answer: the Stage 2 mass (the last "Answer: X kg", in any unit, with
//! decimal commas, ranges and `\boxed{}`), the Stage 1 tool choice (JSON, fenced or not) and
//! grounding boxes in each model family's convention.

use serde_json::Value;

use crate::contracts::{BoxFormat, Tool};

/// A parsed mass.
#[derive(Debug, Clone, PartialEq)]
pub struct ParsedMass {
    pub kg: f64,
    /// The text the number came from.
    pub snippet: String,
    /// When the answer was a range, its ends in kg (the mass is the midpoint).
    pub range_kg: Option<(f64, f64)>,
}

fn normalise(s: &str) -> String {
    let mut t = s
        .replace(
            ['\u{2013}', '\u{2014}', '\u{2212}', '\u{2010}', '\u{2011}'],
            "-",
        )
        .replace(['\u{00A0}', '\u{202F}', '\u{2009}', '\u{2007}'], " ")
        .replace("**", "")
        .replace("__", "")
        .replace("\\approx", " ")
        .replace("\\sim", " ")
        .replace("\\,", " ")
        .replace("\\;", " ")
        .replace("\\ ", " ")
        .replace("\\!", "")
        .replace(['~', '≈'], " ");
    for cmd in ["\\text", "\\mathrm", "\\textrm", "\\mbox", "\\operatorname"] {
        t = t.replace(cmd, " ");
    }
    t.replace(['{', '}', '$'], " ")
}

/// Unit factor to kilograms, and the length of the unit word matched.
fn unit(s: &str) -> Option<(f64, usize)> {
    let lower = s.to_ascii_lowercase();
    // Longest first, so "kg" is not read as "k" + "g" and "grams" not as "g".
    const UNITS: &[(&str, f64)] = &[
        ("kilograms", 1.0),
        ("kilogram", 1.0),
        ("kilos", 1.0),
        ("kilo", 1.0),
        ("kgs", 1.0),
        ("kg", 1.0),
        ("milligrams", 1e-6),
        ("milligram", 1e-6),
        ("mg", 1e-6),
        ("grams", 1e-3),
        ("gram", 1e-3),
        ("gr", 1e-3),
        ("g", 1e-3),
        ("pounds", 0.453_592_37),
        ("pound", 0.453_592_37),
        ("lbs", 0.453_592_37),
        ("lb", 0.453_592_37),
        ("ounces", 0.028_349_523_125),
        ("ounce", 0.028_349_523_125),
        ("oz", 0.028_349_523_125),
    ];
    for (name, f) in UNITS {
        if let Some(rest) = lower.strip_prefix(name) {
            // A unit is a whole word: "g" must not be the start of "given".
            let next = rest.chars().next();
            if next.is_none_or(|c| !c.is_ascii_alphabetic()) {
                return Some((*f, name.len()));
            }
        }
    }
    None
}

/// A number at the start of `s` (after spaces): digits with a decimal point or comma,
/// thousands separators, an exponent. Returns the value and the bytes used.
fn number(s: &str) -> Option<(f64, usize)> {
    let b = s.as_bytes();
    let mut i = 0;
    while i < b.len() && b[i] == b' ' {
        i += 1;
    }
    let start = i;
    while i < b.len() && (b[i].is_ascii_digit() || b[i] == b'.' || b[i] == b',') {
        i += 1;
    }
    let mut raw = s[start..i].trim_end_matches(['.', ',']).to_owned();
    if raw.is_empty() || !raw.as_bytes()[0].is_ascii_digit() && !raw.starts_with('.') {
        return None;
    }
    let end_digits = start + raw.len();
    // Decimal commas and thousands separators.
    let commas = raw.matches(',').count();
    let dots = raw.matches('.').count();
    raw = match (commas, dots) {
        (0, _) => raw,
        (1, 0) => {
            let after = raw.split(',').nth(1).unwrap_or("");
            if after.len() == 3 && !raw.starts_with("0,") {
                raw.replace(',', "") // 1,250 → 1250
            } else {
                raw.replace(',', ".") // 0,35 → 0.35
            }
        }
        (_, 1) if raw.rfind('.') > raw.rfind(',') => raw.replace(',', ""), // 1,250.5
        (_, 0) => raw.replace(',', ""),                                    // 1,250,000
        _ => raw.replace('.', "").replace(',', "."),                       // 1.250,5
    };
    let mut used = end_digits;
    // Exponent: e-2, E+3, × 10^-2.
    let rest = &s[end_digits..];
    let exp = if let Some(r) = rest.strip_prefix(['e', 'E']) {
        let digits: String = r
            .chars()
            .take_while(|c| c.is_ascii_digit() || *c == '-' || *c == '+')
            .collect();
        digits.parse::<i32>().ok().map(|e| (e, 1 + digits.len()))
    } else {
        let t = rest.trim_start();
        let skip = rest.len() - t.len();
        ["× 10^", "x 10^", "×10^", "x10^", "* 10^", "*10^"]
            .iter()
            .find_map(|p| t.strip_prefix(p).map(|r| (r, skip + p.len())))
            .and_then(|(r, pre)| {
                let digits: String = r
                    .chars()
                    .take_while(|c| c.is_ascii_digit() || *c == '-' || *c == '+')
                    .collect();
                digits.parse::<i32>().ok().map(|e| (e, pre + digits.len()))
            })
    };
    let mut v: f64 = raw.parse().ok()?;
    if let Some((e, n)) = exp {
        v *= 10f64.powi(e);
        used += n;
    }
    Some((v, used))
}

/// A quantity at the start of a segment: "- 0.35 kg", "about 300 g", "0.3-0.4 kg",
/// "between 0.3 and 0.4 kg", "0.3 kg to 0.4 kg". Unitless numbers are kilograms when
/// `default_kg`.
fn quantity(seg: &str, default_kg: bool) -> Option<(f64, Option<(f64, f64)>)> {
    let mut s = seg.trim_start();
    // Bullets, dashes of the template ("Answer: - kg"), filler words.
    loop {
        let before = s.len();
        s = s
            .trim_start_matches([' ', '-', ':', '=', '*', '(', '[', '"', '\'', '>'])
            .trim_start();
        for w in [
            "approximately",
            "approx.",
            "approx",
            "about",
            "around",
            "roughly",
            "estimated",
            "estimate",
            "is",
            "of",
            "between",
            "~",
            "circa",
            "ca.",
        ] {
            if s.get(..w.len()).is_some_and(|h| h.eq_ignore_ascii_case(w)) {
                let next = s[w.len()..].chars().next();
                if next.is_none_or(|c| !c.is_ascii_alphabetic()) {
                    s = &s[w.len()..];
                }
            }
        }
        if s.len() == before {
            break;
        }
    }
    let (a, n) = number(s)?;
    let mut rest = &s[n..];
    let u1 = unit(rest.trim_start());
    if let Some((_, len)) = u1 {
        let t = rest.trim_start();
        rest = &t[len..];
    }
    // A second number after "-", "to", "and" makes a range.
    let t = rest.trim_start();
    let sep = ["-", "to ", "and "]
        .iter()
        .find(|p| t.starts_with(**p))
        .map(|p| p.len());
    let second = sep.and_then(|l| {
        let r = &t[l..];
        let (b, m) = number(r)?;
        let after = r[m..].trim_start();
        Some((b, unit(after)))
    });
    let factor = |u: Option<(f64, usize)>| u.map(|u| u.0).or(default_kg.then_some(1.0));
    match second {
        Some((b, u2)) => {
            let f2 = factor(u2.or(u1))?;
            let f1 = factor(u1.or(u2))?;
            let (lo, hi) = (a * f1, b * f2);
            (lo > 0.0 && hi >= lo).then_some(((lo + hi) / 2.0, Some((lo, hi))))
        }
        None => {
            let f = factor(u1)?;
            let kg = a * f;
            (kg > 0.0).then_some((kg, None))
        }
    }
}

/// The mass a reply states: the last "Answer: ..." (or "answer is ...", "final answer"), else
/// the last `\boxed{...}`; None when neither holds a quantity. Leaked reasoning
/// (`<think>…</think>`) is not the answer.
pub fn parse_mass(reply: &str) -> Option<ParsedMass> {
    let text = normalise(&strip_thinking(reply));
    let lower = text.to_ascii_lowercase();
    let mut candidates: Vec<(usize, &str, bool)> = Vec::new();
    let mut from = 0;
    while let Some(i) = lower[from..].find("answer") {
        let at = from + i;
        let after = &text[at + 6..];
        let trimmed = after.trim_start();
        let lead = after.len() - trimmed.len();
        let (skip, ok) = if trimmed.starts_with([':', '：', '-', '=']) {
            (trimmed.chars().next().map_or(1, char::len_utf8), true)
        } else if trimmed.to_ascii_lowercase().starts_with("is") {
            (2, true)
        } else {
            (0, false)
        };
        if ok {
            let seg_start = at + 6 + lead + skip;
            let seg_end = text.floor_char_boundary(
                text[seg_start..]
                    .find('\n')
                    .map(|e| seg_start + e)
                    .unwrap_or(text.len())
                    .min(seg_start + 120),
            );
            candidates.push((at, &text[seg_start..seg_end], true));
        }
        from = at + 6;
    }
    // \boxed{...}: after normalising, the braces are spaces; the word itself remains.
    let mut from = 0;
    while let Some(i) = lower[from..].find("\\boxed") {
        let at = from + i;
        let seg_start = at + 6;
        let seg_end = (seg_start + 60).min(text.len());
        let end = text.floor_char_boundary(seg_end);
        candidates.push((at, &text[seg_start..end], true));
        from = seg_start;
    }
    candidates.sort_by_key(|c| c.0);
    candidates.iter().rev().find_map(|(_, seg, default_kg)| {
        let (kg, range) = quantity(seg, *default_kg)?;
        (kg.is_finite() && kg < 1e6).then(|| ParsedMass {
            kg,
            snippet: seg.trim().chars().take(60).collect(),
            range_kg: range,
        })
    })
}

/// A reply without its leaked reasoning: `<think>…</think>` blocks removed, and everything
/// before a closing `</think>` whose opening tag the server swallowed (Qwen3 thinking models
/// on vLLM without a reasoning parser, llama-server with `--reasoning-format none`).
pub fn strip_thinking(reply: &str) -> String {
    let mut t = match reply.rfind("</think>") {
        Some(end) if !reply[..end].contains("<think>") => {
            reply[end + "</think>".len()..].to_owned()
        }
        _ => reply.to_owned(),
    };
    while let Some(start) = t.find("<think>") {
        match t[start..].find("</think>") {
            Some(len) => t.replace_range(start..start + len + "</think>".len(), ""),
            // Reasoning cut off before its end: no answer follows it.
            None => t.truncate(start),
        }
    }
    t
}

/// The first JSON value in a reply: the whole reply, a fenced block, or the first balanced
/// `{...}` / `[...]` that parses.
pub fn extract_json(reply: &str) -> Option<Value> {
    extract_json_where(reply, |_| true)
}

/// The first JSON value in a reply (as [`extract_json`], think blocks stripped) that `want`
/// accepts: a reply that echoes "[x1, y1, x2, y2]" or mentions other JSON first still gives
/// its answer.
pub fn extract_json_where(reply: &str, want: impl Fn(&Value) -> bool) -> Option<Value> {
    let stripped = strip_thinking(reply);
    let t = stripped.trim();
    let ok = |v: Value| want(&v).then_some(v);
    if let Some(v) = serde_json::from_str(t).ok().and_then(ok) {
        return Some(v);
    }
    let mut rest = t;
    while let Some(start) = rest.find("```") {
        let body = &rest[start + 3..];
        let body = body
            .strip_prefix("json")
            .or_else(|| body.strip_prefix("JSON"))
            .unwrap_or(body);
        let Some(end) = body.find("```") else { break };
        if let Some(v) = serde_json::from_str(body[..end].trim()).ok().and_then(ok) {
            return Some(v);
        }
        rest = &body[end + 3..];
    }
    let bytes = t.as_bytes();
    for open in t.match_indices(['{', '[']).map(|(i, _)| i) {
        if let Some(end) = balanced_end(bytes, open) {
            if let Some(v) = serde_json::from_str(&t[open..=end]).ok().and_then(ok) {
                return Some(v);
            }
        }
    }
    None
}

/// Where the bracket opened at `open` closes (strings and escapes respected).
fn balanced_end(bytes: &[u8], open: usize) -> Option<usize> {
    let (mut depth, mut in_str, mut esc) = (0i32, false, false);
    for (i, &c) in bytes.iter().enumerate().skip(open) {
        if in_str {
            match (esc, c) {
                (true, _) => esc = false,
                (false, b'\\') => esc = true,
                (false, b'"') => in_str = false,
                _ => {}
            }
            continue;
        }
        match c {
            b'"' => in_str = true,
            b'{' | b'[' => depth += 1,
            b'}' | b']' => {
                depth -= 1;
                if depth == 0 {
                    return Some(i);
                }
            }
            _ => {}
        }
    }
    None
}

/// Stage 1's answer: the tools (known ones, in the order given) and the reason.
pub fn parse_tools(reply: &str) -> Option<(Vec<Tool>, String, Vec<String>)> {
    let v = extract_json_where(reply, |v| v.get("tools").is_some_and(Value::is_array))?;
    let list = v.get("tools")?.as_array()?;
    let mut tools = Vec::new();
    let mut unknown = Vec::new();
    for t in list {
        let Some(name) = t.as_str() else { continue };
        match Tool::parse(name) {
            Some(tool) if !tools.contains(&tool) => tools.push(tool),
            Some(_) => {}
            None => unknown.push(name.to_owned()),
        }
    }
    let reason = v
        .get("reason")
        .and_then(Value::as_str)
        .unwrap_or("")
        .to_owned();
    Some((tools, reason, unknown))
}

/// The keys a box comes under in the models' grounding answers.
const BOX_KEYS: [&str; 4] = ["box_2d", "bbox_2d", "bbox", "box"];

/// The first box in a grounding reply, in pixels of an image `w` x `h` (the image the model was
/// sent; the caller scales to the frame).
pub fn parse_box(reply: &str, format: BoxFormat, w: f64, h: f64) -> Option<[f64; 4]> {
    let has_box = |item: &Value| {
        BOX_KEYS
            .iter()
            .any(|k| item.get(*k).is_some_and(Value::is_array))
    };
    let v = extract_json_where(reply, |v| match v {
        Value::Array(a) => a.iter().any(has_box),
        v => has_box(v),
    })?;
    let items: Vec<&Value> = match &v {
        Value::Array(a) => a.iter().collect(),
        Value::Object(_) => vec![&v],
        _ => return None,
    };
    for item in items {
        // An item without a box (a label alone) is skipped, not the end of the list.
        let Some((key, arr)) = BOX_KEYS
            .iter()
            .find_map(|k| item.get(*k).and_then(Value::as_array).map(|a| (*k, a)))
        else {
            continue;
        };
        let n: Vec<f64> = arr.iter().filter_map(Value::as_f64).collect();
        if n.len() != 4 {
            continue;
        }
        // box_2d is Gemini's [ymin, xmin, ymax, xmax] whatever format was assumed.
        let gemini_order = key == "box_2d" || format == BoxFormat::Gemini;
        let [x0, y0, x1, y1] = if gemini_order {
            [n[1], n[0], n[3], n[2]]
        } else {
            [n[0], n[1], n[2], n[3]]
        };
        let normalised = format != BoxFormat::Qwen25 || key == "box_2d";
        let (sx, sy) = if normalised {
            (w / 1000.0, h / 1000.0)
        } else {
            (1.0, 1.0)
        };
        let b = [
            x0.min(x1) * sx,
            y0.min(y1) * sy,
            x0.max(x1) * sx,
            y0.max(y1) * sy,
        ];
        if b[2] - b[0] >= 1.0 && b[3] - b[1] >= 1.0 {
            return Some([b[0].max(0.0), b[1].max(0.0), b[2].min(w), b[3].min(h)]);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    fn kg(s: &str) -> Option<f64> {
        parse_mass(s).map(|p| p.kg)
    }

    fn close(a: Option<f64>, b: f64) -> bool {
        a.is_some_and(|a| (a - b).abs() < 1e-9 * b.max(1.0))
    }

    #[test]
    fn answers_in_every_form_people_and_models_write() {
        let cases: &[(&str, Option<f64>)] = &[
            ("Answer: 0.35 kg", Some(0.35)),
            ("Answer: - 0.35 kg", Some(0.35)),
            ("Answer: -0.35 kg", Some(0.35)),
            ("answer: 0.35kg", Some(0.35)),
            ("ANSWER: 0.35 KG", Some(0.35)),
            ("Answer: 350 g", Some(0.35)),
            ("Answer: 350 grams", Some(0.35)),
            ("Answer: 350g.", Some(0.35)),
            ("Answer: 2 kilograms", Some(2.0)),
            ("Answer: 1 kilogram", Some(1.0)),
            ("Answer: 1.5 lb", Some(1.5 * 0.453_592_37)),
            ("Answer: 2 lbs", Some(2.0 * 0.453_592_37)),
            ("Answer: 3 pounds", Some(3.0 * 0.453_592_37)),
            ("Answer: 8 oz", Some(8.0 * 0.028_349_523_125)),
            ("Answer: 500 mg", Some(0.0005)),
            ("Answer: 0,35 kg", Some(0.35)),
            ("Answer: 1,250 g", Some(1.25)),
            ("Answer: 1.250,5 g", Some(1.2505)),
            ("Answer: 0.3-0.4 kg", Some(0.35)),
            ("Answer: 0.3 – 0.4 kg", Some(0.35)),
            ("Answer: 0.3 to 0.4 kg", Some(0.35)),
            ("Answer: between 300 and 400 g", Some(0.35)),
            ("Answer: 0.3 kg - 0.4 kg", Some(0.35)),
            ("Answer: approximately 0.35 kg", Some(0.35)),
            ("Answer: about 350 g", Some(0.35)),
            ("Answer: ~0.35 kg", Some(0.35)),
            ("Answer: ≈0.35 kg", Some(0.35)),
            ("**Answer:** 0.35 kg", Some(0.35)),
            ("**Answer: 0.35 kg**", Some(0.35)),
            ("Final answer: 0.35 kg", Some(0.35)),
            ("The answer is 0.35 kg.", Some(0.35)),
            ("Answer: 0.35", Some(0.35)),
            ("Answer: 3.5e-1 kg", Some(0.35)),
            ("Answer: 3.5 × 10^-1 kg", Some(0.35)),
            ("Answer: .35 kg", Some(0.35)),
            ("$\\boxed{0.35}$", Some(0.35)),
            ("\\boxed{0.35 \\text{ kg}}", Some(0.35)),
            ("\\boxed{350\\,\\mathrm{g}}", Some(0.35)),
            ("The mass is \\(\\boxed{1.2\\ \\text{kg}}\\)", Some(1.2)),
            (
                "Answer: 0.2 kg\nOn reflection the walls are thicker.\nAnswer: 0.3 kg",
                Some(0.3),
            ),
            (
                "Step 1: the volume is 300 cm³ and the density 1 g/cm³, so 300 g.\nAnswer: 0.3 kg",
                Some(0.3),
            ),
            ("Answer: 0.3 kg ... so \\boxed{0.4 kg}", Some(0.4)),
            ("\\boxed{0.4 kg} Answer: 0.45 kg", Some(0.45)),
            ("Answer：0.35 kg", Some(0.35)),
            ("Answer = 0.35 kg", Some(0.35)),
            ("Answer: 1,5 kg", Some(1.5)),
            ("Answer: - kg", None),
            ("I cannot estimate the weight from these images.", None),
            ("The object weighs roughly 300 g.", None),
            ("", None),
            ("Answer: unknown", None),
            ("Answer: 0 kg", None),
        ];
        let failures: Vec<String> = cases
            .iter()
            .filter(|(s, want)| match want {
                Some(w) => !close(kg(s), *w),
                None => kg(s).is_some(),
            })
            .map(|(s, want)| format!("{s:?}: got {:?}, want {want:?}", kg(s)))
            .collect();
        assert!(cases.len() >= 40);
        assert!(failures.is_empty(), "{}", failures.join("\n"));
    }

    #[test]
    fn ranges_keep_their_ends() {
        let p = parse_mass("Answer: 300-400 g").unwrap();
        assert_eq!(p.range_kg, Some((0.3, 0.4)));
    }

    #[test]
    fn leaked_reasoning_and_echoed_brackets_do_not_hide_the_answer() {
        // Qwen3-VL-Thinking on vLLM without a reasoning parser: the opening tag is swallowed.
        let leaked = "The user wants tools. I think [x1, y1] matters... {maybe}\n</think>\n\n{\"tools\": [\"scale_estimation\"], \"reason\": \"size\"}";
        let (tools, reason, _) = parse_tools(leaked).unwrap();
        assert_eq!(
            (tools, reason.as_str()),
            (vec![Tool::ScaleEstimation], "size")
        );
        let tagged = "<think>Is it {\"tools\": []}? No.</think>{\"tools\": [\"cross_section\"], \"reason\": \"r\"}";
        assert_eq!(parse_tools(tagged).unwrap().0, vec![Tool::CrossSection]);
        // An echoed template before the answer.
        let echoed = "Format: [x1, y1, x2, y2]. Answer: [{\"bbox_2d\": [100, 200, 300, 400], \"label\": \"mug\"}]";
        assert_eq!(
            parse_box(echoed, BoxFormat::Qwen25, 640.0, 480.0),
            Some([100.0, 200.0, 300.0, 400.0])
        );
        // One item without a box does not end the list.
        let partial = "[{\"label\": \"mug\"}, {\"bbox_2d\": [10, 20, 30, 40], \"label\": \"mug\"}]";
        assert_eq!(
            parse_box(partial, BoxFormat::Qwen25, 640.0, 480.0),
            Some([10.0, 20.0, 30.0, 40.0])
        );
        // Reasoning cut off before its end holds no answer.
        assert_eq!(strip_thinking("<think>Let me see {\"tools\": ["), "");
        assert_eq!(strip_thinking("plain"), "plain");
    }

    #[test]
    fn tool_choices_fenced_or_not() {
        let (t, r, u) = parse_tools("```json\n{\"tools\": [\"Scale Estimation\", \"cross_section\", \"magic\"], \"reason\": \"size matters\"}\n```").unwrap();
        assert_eq!(t, vec![Tool::ScaleEstimation, Tool::CrossSection]);
        assert_eq!(r, "size matters");
        assert_eq!(u, vec!["magic".to_owned()]);
        assert!(parse_tools("I would use object detection.").is_none());
        let (t, _, _) =
            parse_tools("Sure! {\"tools\": [], \"reason\": \"frames suffice\"} Hope that helps")
                .unwrap();
        assert!(t.is_empty());
    }

    #[test]
    fn boxes_in_each_convention() {
        let (w, h) = (640.0, 480.0);
        let q3 = parse_box(
            "```json\n[{\"bbox_2d\": [250, 250, 500, 750], \"label\": \"mug\"}]\n```",
            BoxFormat::Qwen3,
            w,
            h,
        )
        .unwrap();
        assert_eq!(q3, [160.0, 120.0, 320.0, 360.0]);
        let q25 = parse_box(
            "[{\"bbox_2d\": [100, 50, 300, 200]}]",
            BoxFormat::Qwen25,
            w,
            h,
        )
        .unwrap();
        assert_eq!(q25, [100.0, 50.0, 300.0, 200.0]);
        let g = parse_box(
            "[{\"box_2d\": [250, 250, 750, 500], \"label\": \"mug\"}]",
            BoxFormat::Gemini,
            w,
            h,
        )
        .unwrap();
        assert_eq!(g, [160.0, 120.0, 320.0, 360.0]);
        // box_2d is Gemini's order even when another format was assumed.
        assert_eq!(
            parse_box("{\"box_2d\": [250, 250, 750, 500]}", BoxFormat::Qwen3, w, h).unwrap(),
            g
        );
        assert!(parse_box("no box here", BoxFormat::Qwen3, w, h).is_none());
        assert!(parse_box("[{\"bbox_2d\": [1, 2, 3]}]", BoxFormat::Qwen3, w, h).is_none());
    }
}
