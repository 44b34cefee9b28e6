//! The shipped reference runs (`experiments/trained/`): every experiment ships three seed
//! runs and one policy, and the policy, evaluated now with the experiment's protocol, does
//! at least as well as recorded when it was shipped.

mod common;

use std::path::Path;

use workbench::evaluation::{Summary, evaluate};
use workbench::experiment::BUILTIN;
use workbench::ppo::PpoPolicy;
use workbench::ppo::log::from_csv;
use workbench::trained::{shipped_policy, shipped_runs};

#[test]
fn shipped_policies_keep_their_recorded_success() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/trained");
    for (name, _) in BUILTIN {
        let runs = shipped_runs(&root, name);
        assert_eq!(runs.len(), 3, "{name}: three seeds shipped");
        for r in &runs {
            let log = from_csv(&std::fs::read_to_string(r.join("train_log.csv")).unwrap()).unwrap();
            assert!(log.len() > 100, "{}", r.display());
            assert!(r.join("eval_summary.json").is_file() && r.join("config.toml").is_file());
        }
        let dir =
            shipped_policy(&root, name).unwrap_or_else(|| panic!("{name}: no shipped policy"));
        let recorded: Summary =
            serde_json::from_str(&std::fs::read_to_string(dir.join("eval_summary.json")).unwrap())
                .unwrap();
        let exp = common::exp(name, &[]);
        let mut policy = PpoPolicy::load(&dir, &exp).unwrap();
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
