//! The module graph has no circles: reading `src/` as text, every `crate::…` and `super::…`
//! path outside tests is an edge between the two sibling modules where the paths part (a
//! child using its parent's items, or a parent its child's, is not an edge), and the graph of
//! those edges must be acyclic at every level. ARCHITECTURE.md lists the layers this keeps.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

type Module = Vec<String>;

/// Every module of the crate (by its path from the crate root) and its source, tests cut off.
fn modules(root: &Path) -> BTreeMap<Module, String> {
    let mut out = BTreeMap::new();
    let mut stack = vec![root.to_path_buf()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            if path.is_dir() {
                stack.push(path);
                continue;
            }
            if path.extension().is_none_or(|e| e != "rs") {
                continue;
            }
            let rel = path.strip_prefix(root).unwrap().with_extension("");
            let mut name: Module = rel
                .iter()
                .map(|c| c.to_string_lossy().into_owned())
                .collect();
            if matches!(
                name.last().map(String::as_str),
                Some("mod" | "lib" | "main")
            ) {
                name.pop();
            }
            let text = std::fs::read_to_string(&path).unwrap();
            let code = text.split("#[cfg(test)]").next().unwrap();
            let code: String = code
                .lines()
                .map(|l| l.split("//").next().unwrap())
                .collect::<Vec<_>>()
                .join("\n");
            out.insert(name, code);
        }
    }
    out
}

/// Identifiers, `::` and the punctuation of `use` groups, in order.
fn tokens(code: &str) -> Vec<String> {
    let mut out = Vec::new();
    let bytes = code.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        let c = bytes[i];
        if c.is_ascii_alphanumeric() || c == b'_' {
            let start = i;
            while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_') {
                i += 1;
            }
            out.push(code[start..i].to_string());
            continue;
        }
        if bytes[i..].starts_with(b"::") {
            out.push("::".into());
            i += 2;
            continue;
        }
        if matches!(c, b'{' | b'}' | b',') {
            out.push((c as char).to_string());
        } else if !c.is_ascii_whitespace() {
            out.push(".".into());
        }
        i += 1;
    }
    out
}

/// The paths `module`'s code names through `crate::` or `super::`, made absolute.
fn references(module: &Module, code: &str) -> Vec<Module> {
    let t = tokens(code);
    let mut out = Vec::new();
    let mut i = 0;
    while i < t.len() {
        if !(t[i] == "crate" || t[i] == "super") || t.get(i + 1).is_none_or(|s| s != "::") {
            i += 1;
            continue;
        }
        let mut base: Module = if t[i] == "crate" {
            Vec::new()
        } else {
            module[..module.len() - 1].to_vec()
        };
        i += 2;
        while t.get(i).is_some_and(|s| s == "super") && t.get(i + 1).is_some_and(|s| s == "::") {
            base.pop();
            i += 2;
        }
        while i < t.len() {
            if t[i] == "{" {
                // A group: the first name of each item.
                let mut depth = 0;
                let mut first = true;
                while i < t.len() {
                    match t[i].as_str() {
                        "{" => depth += 1,
                        "}" => {
                            depth -= 1;
                            if depth == 0 {
                                break;
                            }
                        }
                        "," if depth == 1 => first = true,
                        "::" => {}
                        name if first && depth == 1 => {
                            let mut p = base.clone();
                            p.push(name.to_string());
                            out.push(p);
                            first = false;
                        }
                        _ => {}
                    }
                    i += 1;
                }
                break;
            }
            let word = &t[i];
            if word.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
                base.push(word.clone());
            }
            if t.get(i + 1).is_some_and(|s| s == "::") {
                i += 2;
            } else {
                break;
            }
        }
        out.push(base);
        i += 1;
    }
    out
}

#[test]
fn no_module_imports_a_module_that_imports_it_back() {
    let mods = modules(Path::new("src"));
    assert!(mods.len() > 50, "read {} modules", mods.len());
    let mut graph: BTreeMap<Module, BTreeSet<Module>> = BTreeMap::new();
    for (module, code) in &mods {
        for path in references(module, code) {
            let Some(target) = (1..=path.len())
                .rev()
                .map(|k| path[..k].to_vec())
                .find(|p| mods.contains_key(p))
            else {
                continue;
            };
            let common = module
                .iter()
                .zip(&target)
                .take_while(|(a, b)| a == b)
                .count();
            if common >= module.len() || common >= target.len() {
                continue; // the same module, an ancestor or a descendant
            }
            graph
                .entry(module[..=common].to_vec())
                .or_default()
                .insert(target[..=common].to_vec());
        }
    }
    // The edges a known circle would need exist in the reading: generate's pipeline uses its
    // stages, so the check sees edges at all.
    let generate = ["generate".to_string()];
    assert!(graph.values().flatten().any(|m| m[..] == generate));
    // Depth-first search for a back edge.
    fn visit(
        v: &Module,
        graph: &BTreeMap<Module, BTreeSet<Module>>,
        state: &mut BTreeMap<Module, bool>,
        path: &mut Vec<Module>,
    ) -> Option<Vec<Module>> {
        match state.get(v) {
            Some(true) => return None,
            Some(false) => {
                let at = path.iter().position(|p| p == v).unwrap();
                let mut circle = path[at..].to_vec();
                circle.push(v.clone());
                return Some(circle);
            }
            None => {}
        }
        state.insert(v.clone(), false);
        path.push(v.clone());
        for w in graph.get(v).into_iter().flatten() {
            if let Some(c) = visit(w, graph, state, path) {
                return Some(c);
            }
        }
        path.pop();
        state.insert(v.clone(), true);
        None
    }
    let mut state = BTreeMap::new();
    for v in graph.keys() {
        if let Some(circle) = visit(v, &graph, &mut state, &mut Vec::new()) {
            let names: Vec<String> = circle.iter().map(|m| m.join("::")).collect();
            panic!("import circle: {}", names.join(" → "));
        }
    }
}
