//! The generated reference (`docs/src/reference/`): the committed pages are what the code
//! generates now, and a stale page is caught, naming it.

mod common;

use std::path::Path;

use common::{stderr, workbench};

#[test]
fn the_committed_reference_is_current_and_a_stale_page_is_named() {
    let o = workbench(&["reference", "--check"]);
    assert!(
        o.status.success(),
        "the reference is stale: run `workbench reference`: {}",
        stderr(&o)
    );
    let dir = tempfile::tempdir().unwrap();
    let copy = dir.path().join("reference");
    let o = workbench(&["-q", "reference", "--out", copy.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let committed = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/src/reference");
    for page in ["fields.md", "cli.md", "metrics.md"] {
        assert_eq!(
            std::fs::read_to_string(copy.join(page)).unwrap(),
            std::fs::read_to_string(committed.join(page)).unwrap(),
            "{page}"
        );
    }
    // Every field of the table is on the page, with its unit and limit.
    let fields = std::fs::read_to_string(copy.join("fields.md")).unwrap();
    for needle in [
        "| `dynamics.dt_s` | s | `1.0` | [0.001, 3600] |",
        "| `algorithm.ppo.gamma` | - | `0.99` | [0, 1] |",
        "| `network.hidden` | units | — | 1 to 16 integers, each 1..=4096 |",
        "| `run.total_timesteps` | steps | `1000000` |",
    ] {
        assert!(fields.contains(needle), "{needle} missing from fields.md");
    }
    let cli = std::fs::read_to_string(copy.join("cli.md")).unwrap();
    assert!(cli.contains("## `workbench run`") && cli.contains("--continue"));
    // A stale page fails the check, named.
    std::fs::write(copy.join("metrics.md"), "edited by hand\n").unwrap();
    let o = workbench(&["reference", "--check", "--out", copy.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("metrics.md") && !stderr(&o).contains("fields.md"),
        "{}",
        stderr(&o)
    );
}
