//! `workbench figures` through the built binary: every expected file exists with the expected
//! size and real content (pixel variance, several colours, the obstacles' blue present).

mod common;

use common::{short_run, workbench};

use std::collections::HashSet;
use std::path::Path;

/// Checks a PNG's size and that it is a real picture, not a blank canvas.
fn check_png(path: &Path, size: Option<(u32, u32)>) {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .to_rgb8();
    if let Some(s) = size {
        assert_eq!(img.dimensions(), s, "{}", path.display());
    }
    let px: Vec<[u8; 3]> = img.pixels().map(|p| p.0).collect();
    let colours: HashSet<[u8; 3]> = px.iter().copied().collect();
    assert!(
        colours.len() >= 8,
        "{}: {} colours",
        path.display(),
        colours.len()
    );
    let lum: Vec<f64> = px
        .iter()
        .map(|p| (p[0] as f64 + p[1] as f64 + p[2] as f64) / 3.0)
        .collect();
    let mean = lum.iter().sum::<f64>() / lum.len() as f64;
    let var = lum.iter().map(|l| (l - mean).powi(2)).sum::<f64>() / lum.len() as f64;
    assert!(var > 50.0, "{}: luminance variance {var}", path.display());
    let non_white = px.iter().filter(|p| p.iter().any(|&c| c < 240)).count();
    assert!(
        non_white > px.len() / 100,
        "{}: almost blank",
        path.display()
    );
}

fn blue_share(path: &Path) -> f64 {
    let img = image::open(path).unwrap().to_rgb8();
    let blue = img
        .pixels()
        .filter(|p| p.0[2] > 180 && p.0[0] < 140 && p.0[1] < 170)
        .count();
    blue as f64 / (img.width() * img.height()) as f64
}

#[test]
fn figures_of_static_circle_from_a_run_directory() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    short_run("static_circle", &run, "1024", &[]);
    let figs = dir.path().join("figs");
    let o = workbench(&[
        "figures",
        "--experiment",
        "static_circle",
        "--runs",
        run.to_str().unwrap(),
        "--out",
        figs.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    check_png(&figs.join("fig01a_env_circle.png"), Some((910, 920)));
    check_png(&figs.join("fig02a_reward_circle.png"), Some((1000, 620)));
    check_png(&figs.join("fig03_heading_circle.png"), Some((1010, 1020)));
    // Four circles of 200–300 m radius cover ≈ 7 % of the 4 km map.
    let b = blue_share(&figs.join("fig01a_env_circle.png"));
    assert!((0.03..0.12).contains(&b), "obstacle blue share {b}");
    // The failed test episodes, flown again: the barely trained policy fails most starts,
    // each track ending in a red × (the only red of a map without separation rings).
    let eval: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("eval_summary.json")).unwrap()).unwrap();
    let failed = eval["episodes"].as_u64().unwrap() - eval["successes"].as_u64().unwrap();
    assert!(failed > 10, "{failed} failed episodes");
    let fail_png = figs.join("failures_static_circle.png");
    check_png(&fail_png, Some((1010, 1020)));
    let img = image::open(&fail_png).unwrap().to_rgb8();
    let red = img
        .pixels()
        .filter(|p| p.0[0] > 190 && p.0[1] < 80 && p.0[2] < 80)
        .count();
    assert!(red > 100, "{red} red pixels for {failed} failures");
    let gif = std::fs::read(figs.join("anim_static_circle.gif")).unwrap();
    assert_eq!(&gif[..6], b"GIF89a");
    let frames = image::codecs::gif::GifDecoder::new(std::io::Cursor::new(gif)).unwrap();
    let n = image::AnimationDecoder::into_frames(frames).count();
    assert!(n > 10, "{n} frames");
}

#[test]
fn figures_of_the_deterministic_intruders_and_the_reward_term() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    // Untrained episodes last up to the 450-step cap: 4 × 1024 steps finish some.
    short_run("moving_deterministic", &run, "4096", &[]);
    let figs = dir.path().join("figs");
    let o = workbench(&[
        "-q",
        "figures",
        "--experiment",
        "moving_deterministic",
        "--runs",
        run.to_str().unwrap(),
        "--out",
        figs.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in [
        "fig07b_reward_deterministic.png",
        "fig11_min_distance_deterministic.png",
    ] {
        check_png(&figs.join(f), Some((1000, 620)));
    }
    check_png(&figs.join("fig10_demo_deterministic.png"), None);
    // The reward term needs no run; the stochastic case's other figures do.
    let o = workbench(&[
        "figures",
        "--experiment",
        "moving_stochastic",
        "--runs",
        run.to_str().unwrap(),
        "--out",
        figs.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("not drawn: fig08_demo_stochastic") && err.contains("lack data"),
        "{err}"
    );
    check_png(&figs.join("fig06_reward_term.png"), Some((1000, 620)));
    // Unknown experiment names are refused.
    let o = workbench(&[
        "figures",
        "--experiment",
        "nope",
        "--out",
        figs.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
}

#[test]
fn a_new_scenario_is_one_toml_file() {
    // A copy of the circle case with one obstacle moved and the inflated case's 75 m
    // separation, under a new name, in its own experiments folder: nothing else is added.
    let dir = tempfile::tempdir().unwrap();
    let exps = dir.path().join("exps");
    std::fs::create_dir(&exps).unwrap();
    let src = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("experiments/static_circle.toml"),
    )
    .unwrap();
    let text = src
        .replace("name = \"static_circle\"", "name = \"my_case\"")
        .replace("center_m = [1160.0, 1560.0]", "center_m = [1500.0, 1500.0]")
        .replace("separation_m = 0.0", "separation_m = 75.0");
    assert_ne!(text, src);
    std::fs::write(exps.join("my_case.toml"), text).unwrap();
    let ed = exps.to_str().unwrap();

    let o = workbench(&["--experiments-dir", ed, "list"]);
    assert!(String::from_utf8_lossy(&o.stdout).contains("my_case"));
    let o = workbench(&[
        "--experiments-dir",
        ed,
        "bench",
        "env",
        "--experiment",
        "my_case",
        "--steps",
        "20000",
    ]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).contains("my_case"));

    let run = dir.path().join("run");
    common::short_run("my_case", &run, "1024", &["--experiments-dir", ed]);
    let figs = dir.path().join("figs");
    let o = workbench(&[
        "--experiments-dir",
        ed,
        "-q",
        "figures",
        "--experiment",
        "my_case",
        "--runs",
        run.to_str().unwrap(),
        "--out",
        figs.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", common::stderr(&o));
    let mut written: Vec<String> = std::fs::read_dir(&figs)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    written.sort();
    assert_eq!(
        written,
        [
            "anim_my_case.gif",
            "failures_my_case.png",
            "my_case_env.png",
            "my_case_heading.png",
            "my_case_min_distance.png",
            "my_case_reward.png"
        ]
    );
    for f in &written[1..] {
        check_png(&figs.join(f), None);
    }
    // The moved obstacle is drawn where the file says: the map's blue share is that of the
    // paper case (same radii), give or take the 75 m rings.
    let b = blue_share(&figs.join("my_case_env.png"));
    assert!((0.03..0.12).contains(&b), "obstacle blue share {b}");
}

/// Counts pixels within 30 of `c` on every channel.
fn near(path: &Path, c: [u8; 3]) -> usize {
    let img = image::open(path).unwrap().to_rgb8();
    img.pixels()
        .filter(|p| {
            p.0.iter()
                .zip(c)
                .all(|(&a, b)| (a as i32 - b as i32).abs() < 30)
        })
        .count()
}

#[test]
fn figures_of_a_multi_agent_scenario() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let o = workbench(&[
        "-q",
        "run",
        "multi_swap_2",
        "--out",
        run.to_str().unwrap(),
        "--steps",
        "100000",
        "--set",
        "evaluation.protocol.episodes=20",
        "--set",
        "run.eval_episodes=10",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let figs = dir.path().join("figs");
    let o = workbench(&[
        "figures",
        "--experiment",
        "multi_swap_2",
        "--runs",
        run.to_str().unwrap(),
        "--out",
        figs.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let episode = figs.join("multi_swap_2_episode.png");
    check_png(&episode, Some((1010, 1020)));
    // Both aircraft in their colours (the palette's first two: blue, orange).
    assert!(near(&episode, [31, 119, 180]) > 500, "aircraft 0's blue");
    assert!(near(&episode, [255, 127, 14]) > 500, "aircraft 1's orange");
    let pairs = figs.join("multi_swap_2_pair_separation.png");
    check_png(&pairs, Some((1200, 620)));
    // The separation line is red across the plot; one pair's column of 20 points.
    assert!(near(&pairs, [215, 40, 40]) > 2000, "separation line");
    assert!(near(&pairs, [31, 119, 180]) > 100, "the pair's points");
    check_png(&figs.join("multi_swap_2_env.png"), Some((910, 920)));
    // One ownship's animation and failure map are not drawn for several aircraft.
    assert!(!figs.join("anim_multi_swap_2.gif").exists());
}
