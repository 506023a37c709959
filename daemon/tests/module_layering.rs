//! The crates form layers (contract ← robot ← core ← daemon; the tools beside the daemon, on
//! core), and inside each crate the modules do too: no file reaches (through `crate::…`
//! paths) a module that reaches back to it. A circle makes a reader hold two files in mind
//! to understand either.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// Top-level module name → the top-level modules its file (or directory) refers to.
fn module_graph(src: &Path) -> BTreeMap<String, BTreeSet<String>> {
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    let mut files = Vec::new();
    for entry in std::fs::read_dir(src).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            for inner in std::fs::read_dir(&path).unwrap() {
                files.push((
                    path.file_name().unwrap().to_string_lossy().into_owned(),
                    inner.unwrap().path(),
                ));
            }
        } else if path.extension().is_some_and(|e| e == "rs") {
            let name = path.file_stem().unwrap().to_string_lossy().into_owned();
            if name != "lib" && name != "main" {
                files.push((name, path));
            }
        }
    }
    let modules: BTreeSet<String> = files.iter().map(|(m, _)| m.clone()).collect();
    for (module, path) in &files {
        if path.extension().is_none_or(|e| e != "rs") {
            continue;
        }
        let text = std::fs::read_to_string(path).unwrap();
        let refs = graph.entry(module.clone()).or_default();
        for (i, _) in text.match_indices("crate::") {
            let rest = &text[i + "crate::".len()..];
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if modules.contains(&name) && name != *module {
                refs.insert(name);
            }
        }
    }
    graph
}

/// A circle through the graph, if there is one.
fn find_circle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        node: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(at) = path.iter().position(|n| n == node) {
            let mut circle = path[at..].to_vec();
            circle.push(node.to_owned());
            return Some(circle);
        }
        if done.contains(node) {
            return None;
        }
        path.push(node.to_owned());
        for next in graph.get(node).into_iter().flatten() {
            if let Some(c) = visit(next, graph, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(node.to_owned());
        None
    }
    let mut done = BTreeSet::new();
    graph
        .keys()
        .find_map(|n| visit(n, graph, &mut Vec::new(), &mut done))
}

#[test]
fn the_modules_of_every_crate_have_no_import_circle() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for (src, module) in [
        ("robot/src", "kinematics"),
        ("core/src", "pipeline"),
        ("src", "runtime"),
        ("../ipc/src", "messages"),
    ] {
        let graph = module_graph(&root.join(src));
        assert!(graph.contains_key(module), "{src}: {graph:#?}");
        assert_eq!(find_circle(&graph), None, "{src}: {graph:#?}");
    }
}

/// A manifest, by its path from this crate's directory.
fn manifest(path: &str) -> toml::Table {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(path);
    std::fs::read_to_string(&path).unwrap().parse().unwrap()
}

/// The `[dependencies]` of a crate's manifest: name → its table (or version string).
fn dependencies(path: &str) -> BTreeMap<String, toml::Value> {
    manifest(path)
        .get("dependencies")
        .and_then(|d| d.as_table())
        .map(|t| t.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
        .unwrap_or_default()
}

fn features_of(dependency: &toml::Value) -> Vec<String> {
    dependency
        .get("features")
        .and_then(|f| f.as_array())
        .map(|a| a.iter().filter_map(|f| f.as_str().map(str::to_owned)).collect())
        .unwrap_or_default()
}

#[test]
fn the_planning_core_sees_the_contract_but_not_the_transport() {
    let core = dependencies("core/Cargo.toml");
    assert!(core.keys().all(|d| !d.starts_with("iceoryx2")), "{core:#?}");
    assert!(
        !core.contains_key("dgvd") && !core.contains_key("dgv-tools"),
        "{core:#?}"
    );
    assert!(features_of(&core["dgv-ipc"]).is_empty(), "{core:#?}");
    let recording = dependencies("../tools/recording/Cargo.toml");
    assert!(
        recording
            .keys()
            .all(|d| !d.starts_with("iceoryx2") && d != "dgv-core"),
        "{recording:#?}"
    );
    assert!(features_of(&recording["dgv-ipc"]).is_empty(), "{recording:#?}");
    let robot = dependencies("robot/Cargo.toml");
    assert!(
        robot
            .keys()
            .all(|d| !d.starts_with("iceoryx2") && !d.starts_with("dgv-core")),
        "{robot:#?}"
    );
    assert!(features_of(&robot["dgv-ipc"]).is_empty(), "{robot:#?}");
    // The contract crate must not switch its transport on by default.
    let ipc = manifest("../ipc/Cargo.toml");
    assert!(ipc["features"].get("default").is_none(), "{ipc:#?}");
    // The workspace's entry adds no feature either: crates opt in where they talk IPC.
    let workspace = manifest("../Cargo.toml");
    assert!(features_of(&workspace["workspace"]["dependencies"]["dgv-ipc"]).is_empty());
}

#[test]
fn the_trainer_and_the_cli_do_not_depend_on_the_runtime() {
    let tools = dependencies("../tools/Cargo.toml");
    assert!(
        tools.contains_key("dgv-core") && !tools.contains_key("dgvd"),
        "{tools:#?}"
    );
    // `dgv echo` and the other IPC clients build without candle and Foxglove
    // (`cargo build -p dgv-tools --no-default-features`, run by tools/test.sh).
    for heavy in ["candle-core", "candle-nn", "foxglove"] {
        let optional = tools[heavy].get("optional").and_then(|o| o.as_bool());
        assert_eq!(optional, Some(true), "{heavy} must sit behind a feature");
    }
}

#[test]
fn the_circle_finder_finds_a_circle() {
    let graph = BTreeMap::from([
        ("a".to_string(), BTreeSet::from(["b".to_string()])),
        ("b".to_string(), BTreeSet::from(["c".to_string()])),
        ("c".to_string(), BTreeSet::from(["a".to_string()])),
    ]);
    assert_eq!(find_circle(&graph).map(|c| c.len()), Some(4));
}

#[test]
fn the_dgv_tool_modules_have_no_import_circle() {
    let graph = module_graph(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../tools/src"));
    assert!(graph.contains_key("commands") && graph.contains_key("dataset"));
    assert_eq!(find_circle(&graph), None, "{graph:#?}");
}
