//! The recordings' blueprint, logged as rerun's own blueprint archetypes. The SDK's builder
//! (rerun 0.36) cannot set a plot's time axis, and without one every training plot opens
//! on a narrow window around the time cursor; here each time-series view carries a
//! `TimeAxis` spanning the whole run and `VisibleTimeRanges` covering all of it.

use rerun::RecordingStream;
use rerun::external::re_log_types::BlueprintActivationCommand;
use rerun::external::re_sdk_types::blueprint::archetypes::{
    ContainerBlueprint, PanelBlueprint, TimeAxis, TimePanelBlueprint, ViewBlueprint, ViewContents,
    ViewportBlueprint, VisibleTimeRanges,
};
use rerun::external::re_sdk_types::blueprint::components::{
    ContainerKind, IncludedContent, LinkAxis, PanelState, QueryExpression, RootContainer, RowShare,
    ViewClass,
};
use rerun::external::re_sdk_types::datatypes::{
    TimeInt, TimeRange, TimeRangeBoundary, Uuid, VisibleTimeRange,
};

/// One node of the layout.
pub(crate) enum Node {
    /// A view: rerun class (`2D`, `TimeSeries`, `TextDocument`), title, entity queries.
    View {
        class: &'static str,
        name: String,
        contents: Vec<String>,
    },
    /// A container and its children, with optional column / row shares.
    Container {
        kind: ContainerKind,
        children: Vec<Node>,
        shares: Option<Vec<f32>>,
    },
}

impl Node {
    pub(crate) fn view(class: &'static str, name: impl Into<String>, contents: &[String]) -> Self {
        Node::View {
            class,
            name: name.into(),
            contents: contents.to_vec(),
        }
    }
    pub(crate) fn container(
        kind: ContainerKind,
        children: Vec<Node>,
        shares: Option<&[f32]>,
    ) -> Self {
        Node::Container {
            kind,
            children,
            shares: shares.map(<[f32]>::to_vec),
        }
    }
}

/// How the plots open: the timeline and its extent.
pub(crate) struct Opening<'a> {
    /// The time panel's timeline.
    pub timeline: &'a str,
    /// The x range of every time-series view on it (`None`: all data).
    pub extent: Option<[i64; 2]>,
}

struct Writer<'a> {
    rec: &'a RecordingStream,
    opening: &'a Opening<'a>,
    next: u64,
}

impl Writer<'_> {
    /// Logs `node`; returns its blueprint path and id.
    fn log(&mut self, node: &Node) -> rerun::RecordingStreamResult<(String, Uuid)> {
        self.next += 1;
        // Deterministic ids (a counter in a version-4-shaped UUID): the same run gives the
        // same recording.
        let n = self.next;
        let id = format!(
            "{:08x}-0000-4000-8000-{:012x}",
            n as u32,
            n & 0xffff_ffff_ffff
        );
        let mut bytes = [0u8; 16];
        bytes[..4].copy_from_slice(&(n as u32).to_be_bytes());
        bytes[6] = 0x40;
        bytes[8] = 0x80;
        bytes[10..].copy_from_slice(&n.to_be_bytes()[2..]);
        let uuid = Uuid { bytes };
        match node {
            Node::View {
                class,
                name,
                contents,
            } => {
                let path = format!("view/{id}");
                self.rec.log(
                    format!("{path}/ViewContents"),
                    &ViewContents::new(contents.iter().map(|q| QueryExpression(q.clone().into()))),
                )?;
                self.rec.log(
                    path.as_str(),
                    &ViewBlueprint::new(ViewClass((*class).into()))
                        .with_display_name(name.as_str())
                        .with_space_origin("/"),
                )?;
                if *class == "TimeSeries" {
                    let bound = |t: Option<i64>| match t {
                        Some(t) => TimeRangeBoundary::Absolute(TimeInt(t)),
                        None => TimeRangeBoundary::Infinite,
                    };
                    let range = TimeRange {
                        start: bound(self.opening.extent.map(|e| e[0])),
                        end: bound(self.opening.extent.map(|e| e[1])),
                    };
                    self.rec.log(
                        format!("{path}/TimeAxis"),
                        &TimeAxis::new()
                            .with_link(LinkAxis::Independent)
                            .with_view_range(range),
                    )?;
                    self.rec.log(
                        format!("{path}/VisibleTimeRanges"),
                        &VisibleTimeRanges::new([VisibleTimeRange {
                            timeline: self.opening.timeline.into(),
                            range: TimeRange {
                                start: TimeRangeBoundary::Infinite,
                                end: TimeRangeBoundary::Infinite,
                            },
                        }]),
                    )?;
                }
                Ok((path, uuid))
            }
            Node::Container {
                kind,
                children,
                shares,
            } => {
                let paths = children
                    .iter()
                    .map(|c| self.log(c).map(|(p, _)| p))
                    .collect::<rerun::RecordingStreamResult<Vec<_>>>()?;
                let path = format!("container/{id}");
                let mut arch = ContainerBlueprint::new(*kind)
                    .with_contents(paths.iter().map(|p| IncludedContent(p.clone().into())));
                if let Some(s) = shares {
                    arch = match kind {
                        ContainerKind::Horizontal => arch.with_col_shares(s.iter().copied()),
                        _ => arch.with_row_shares(s.iter().map(|&x| RowShare(x.into()))),
                    };
                }
                self.rec.log(path.as_str(), &arch)?;
                Ok((path, uuid))
            }
        }
    }
}

/// Sends the layout `root` as the recording's active and default blueprint.
pub(crate) fn send(
    rec: &RecordingStream,
    application_id: &'static str,
    root: &Node,
    opening: &Opening,
) -> rerun::RecordingStreamResult<()> {
    let (bp, storage) = rerun::RecordingStreamBuilder::new(application_id)
        .blueprint()
        .memory()?;
    bp.set_time_sequence("blueprint", 0);
    let mut w = Writer {
        rec: &bp,
        opening,
        next: 0,
    };
    let (_, root_id) = w.log(root)?;
    bp.log(
        "viewport",
        &ViewportBlueprint::new().with_root_container(RootContainer(root_id)),
    )?;
    bp.log(
        "time_panel",
        &TimePanelBlueprint::new()
            .with_timeline(opening.timeline)
            .with_state(PanelState::Expanded),
    )?;
    // The side panels (entity tree, selection) start folded: the views get the screen, and
    // one click on their toggles brings them back.
    for panel in ["blueprint_panel", "selection_panel"] {
        bp.log(
            panel,
            &PanelBlueprint::new().with_state(PanelState::Collapsed),
        )?;
    }
    let _ = bp.flush_blocking(); // a memory sink: nothing to fail
    let msgs = storage.take();
    let Some(id) = msgs.first().map(|m| m.store_id().clone()) else {
        return Ok(());
    };
    rec.send_blueprint(
        msgs,
        BlueprintActivationCommand {
            blueprint_id: id,
            make_active: true,
            make_default: true,
        },
    );
    Ok(())
}
