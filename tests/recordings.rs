//! The committed recordings are exactly what the commands in recordings/README.md make.

use std::path::Path;
use std::process::Command;

/// Splits a shell line into words, honouring double quotes.
fn words(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut cur = String::new();
    let mut quoted = false;
    for c in line.chars() {
        match c {
            '"' => quoted = !quoted,
            ' ' if !quoted => {
                if !cur.is_empty() {
                    out.push(std::mem::take(&mut cur));
                }
            }
            _ => cur.push(c),
        }
    }
    if !cur.is_empty() {
        out.push(cur);
    }
    out
}

#[test]
fn recordings_regenerate_byte_for_byte_from_their_readme() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("recordings/README.md")).unwrap();
    let tmp = crate::common::TempDir::new("recordings");
    let mut checked = 0;
    for line in readme
        .lines()
        .filter(|l| l.starts_with("physquant synth recordings/"))
    {
        let mut args = words(line);
        args.remove(0);
        let committed = root.join(&args[1]);
        let name = committed.file_name().unwrap().to_owned();
        args[1] = tmp.join(&name).display().to_string();
        let out = Command::new(crate::common::bin())
            .args(&args)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{line}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let fresh = std::fs::read(tmp.join(&name)).unwrap();
        let old = std::fs::read(&committed).unwrap();
        assert!(
            old.len() < 2_000_000,
            "{} is {} bytes",
            committed.display(),
            old.len()
        );
        assert!(
            fresh == old,
            "{} differs from what `{line}` makes",
            committed.display()
        );
        checked += 1;
    }
    assert_eq!(checked, 3);
}
