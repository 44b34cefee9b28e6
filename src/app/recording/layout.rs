//! The blueprint's layout of run and evaluation recordings.

use super::*;

/// The layout: the airspace over the minimum-separation figure and the how-to text (tabs),
/// beside the time series — training metrics and validation for `run.rrd`, the per-step
/// separation for `eval.rrd` (of each aircraft, in its colour, for a `multi` scenario).
pub(super) fn layout(training: Option<&[&Metric]>, multi: bool) -> Node {
    let q = |s: &str| vec![s.to_string()];
    let mut series: Vec<Node> = Vec::new();
    if let Some(metrics) = training {
        // One view per `Plot::Series` view name, in the order the metrics first name it.
        let mut views: Vec<(&str, Vec<String>)> = Vec::new();
        for m in metrics {
            if let Plot::Series { view, .. } = m.plot {
                let entry = format!("+ /train/{}", m.name);
                match views.iter_mut().find(|(v, _)| *v == view) {
                    Some((_, e)) => e.push(entry),
                    None => views.push((view, vec![entry])),
                }
            }
        }
        for (view, entries) in views {
            series.push(Node::view("TimeSeries", view, &entries));
        }
        series.push(Node::view(
            "TimeSeries",
            "Validation success (during training)",
            &[
                "+ /validation/success_rate".into(),
                "+ /test/success_rate".into(),
            ],
        ));
    } else if multi {
        // Each aircraft's distance to its nearest hazard, one line per aircraft.
        series.push(Node::view(
            "TimeSeries",
            "Separation per aircraft (evaluation)",
            &[
                "+ /eval/aircraft/**".into(),
                "+ /eval/min_separation".into(),
            ],
        ));
    } else {
        // eval.rrd opens on `eval_step`, where the per-step separation lives.
        series.push(Node::view(
            "TimeSeries",
            "Separation (evaluation)",
            &["+ /eval/separation".into(), "+ /eval/min_separation".into()],
        ));
    }
    let left = Node::container(
        ContainerKind::Vertical,
        vec![
            Node::view("2D", "Airspace", &q("+ /map/**")),
            Node::container(
                ContainerKind::Tabs,
                vec![
                    Node::view(
                        "2D",
                        "Minimum separation per test episode",
                        &q("+ /min_separation/**"),
                    ),
                    Node::view("TextDocument", "About this recording", &q("+ /about")),
                ],
                None,
            ),
        ],
        Some(&[3.0, 2.0]),
    );
    Node::container(
        ContainerKind::Horizontal,
        vec![left, Node::container(ContainerKind::Vertical, series, None)],
        Some(&[3.0, 2.0]),
    )
}
