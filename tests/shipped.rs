//! Slow test (`slow_` prefix). The shipped reference runs (`experiments/trained/`): every experiment ships three seed
//! runs and one policy, and the policy, evaluated now with the experiment's protocol, does
//! at least as well as recorded when it was shipped.

mod common;

use std::path::Path;

use workbench::agents::ppo::PpoPolicy;
use workbench::app::run_dir::{shipped_policy, shipped_runs};
use workbench::protocol::{Summary, evaluate};
use workbench::sim::experiment::BUILTIN;

#[test]
fn slow_shipped_policies_keep_their_recorded_success() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/trained");
    for (name, _) in BUILTIN {
        let runs = shipped_runs(&root, name);
        assert_eq!(runs.len(), 3, "{name}: three seeds shipped");
        for r in &runs {
            let log = r.read_log().unwrap();
            assert!(log.len() > 100, "{}", r.path().display());
            assert_eq!(r.read_experiment().unwrap().name, *name);
            r.read_eval().unwrap();
        }
        let dir =
            shipped_policy(&root, name).unwrap_or_else(|| panic!("{name}: no shipped policy"));
        let recorded: Summary = dir.read_eval().unwrap();
        let exp = common::exp(name, &[]);
        let mut policy = PpoPolicy::load(&dir.checkpoint(), &exp).unwrap();
        let (now, _) = evaluate(&exp, &mut policy);
        assert_eq!(now.episodes, recorded.episodes, "{name}: same protocol");
        assert!(
            now.successes >= recorded.successes,
            "{name}: {} / {} now, {} recorded",
            now.successes,
            now.episodes,
            recorded.successes
        );
    }
}
