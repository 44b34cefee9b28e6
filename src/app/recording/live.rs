//! Live viewing: a recording also streamed to a rerun viewer while it is written
//! (`--connect [URL]`, `--spawn`, named as in rerun's own `RerunArgs`). The `.rrd` file is
//! written either way and is the record; the live stream is best effort.
//!
//! rerun's gRPC sink applies back-pressure: when the viewer is absent or stops reading, its
//! `send` blocks once its queue of 100 messages is full, and dropping it waits for a flush.
//! A training must never wait for a viewer, so the sink here hands messages to a thread of
//! its own through a bounded queue and drops (and counts) what does not fit; at the end it
//! gives the viewer [`CLOSE_TIMEOUT`] to take the rest, then leaves.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, TrySendError, sync_channel};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use rerun::external::re_log_types::{BlueprintActivationCommand, LogMsg};
use rerun::sink::{GrpcSink, LogSink, SinkFlushError};

use crate::error::{Error, Result};

/// The address a viewer started with `rerun` listens on (rerun's default).
pub const DEFAULT_URL: &str = "rerun+http://127.0.0.1:9876/proxy";

/// Messages waiting for the viewer before new ones are dropped (each is a batch of rows).
const QUEUE: usize = 4096;

/// How long the end of a run waits for the viewer to take what is queued.
pub const CLOSE_TIMEOUT: Duration = Duration::from_secs(3);

/// Where a recording is streamed live, besides its file.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum LiveView {
    /// Only the file (the default).
    #[default]
    Off,
    /// A running viewer (or any rerun gRPC proxy) at this `rerun+http://…/proxy` URL.
    Connect(String),
    /// A viewer started for this run from the `rerun` binary on `PATH`.
    Spawn,
}

impl LiveView {
    /// Checks a `--connect` URL before any work starts.
    pub fn connect(url: &str) -> Result<Self> {
        parse_url(url)?;
        Ok(LiveView::Connect(url.to_string()))
    }

    /// Opens the live sink, or explains on stderr why there is none (the run goes on:
    /// an absent viewer never stops a training).
    pub(crate) fn open(&self) -> Option<LiveSink> {
        let url = match self {
            LiveView::Off => return None,
            LiveView::Connect(url) => url.clone(),
            LiveView::Spawn => {
                let opts = rerun::SpawnOptions {
                    new: true,
                    ..Default::default()
                };
                match rerun::spawn(&opts) {
                    Ok(info) => format!("rerun+http://127.0.0.1:{}/proxy", info.port),
                    Err(e) => {
                        eprintln!(
                            "warning: --spawn: could not start a rerun viewer ({e}); install one \
                             with `pip install rerun-sdk==0.36.3` or `cargo install rerun-cli \
                             --version 0.36.3 --locked`. The run goes on and writes its .rrd."
                        );
                        return None;
                    }
                }
            }
        };
        let uri = parse_url(&url).ok()?;
        Some(LiveSink::start(url, GrpcSink::new(uri)))
    }
}

fn parse_url(url: &str) -> Result<rerun::external::re_uri::ProxyUri> {
    use rerun::external::re_uri::RedapUri;
    match url.parse::<RedapUri>() {
        Ok(RedapUri::Proxy(uri)) => Ok(uri),
        Ok(_) => Err(Error::Usage(format!(
            "--connect {url}: not a viewer's proxy address (expected e.g. {DEFAULT_URL})"
        ))),
        Err(e) => Err(Error::Usage(format!(
            "--connect {url}: {e} (expected e.g. {DEFAULT_URL})"
        ))),
    }
}

enum Item {
    Msg(LogMsg),
    Blueprint(Vec<LogMsg>, BlueprintActivationCommand),
}

struct Shared {
    url: String,
    tx: Mutex<Option<SyncSender<Item>>>,
    dropped: AtomicU64,
    warned: AtomicBool,
    /// Whether the viewer was ever seen connected (the forwarding thread looks after each
    /// message; it cannot while rerun's sink blocks on a viewer that never came).
    seen_connected: AtomicBool,
    /// Whether a viewer was connected when the stream ended, once it has taken everything.
    done: Mutex<Option<Receiver<bool>>>,
}

/// How the live stream ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Closed {
    /// The viewer took everything that was queued.
    Delivered,
    /// It was connected but did not take the end of the stream in time.
    TimedOut,
    /// No viewer was connected at the end (never there, or gone).
    NoViewer,
}

/// A [`LogSink`] that forwards to a viewer without ever blocking the caller. Clones share
/// the queue: the recording owns one, the [`super::Recorder`] keeps one to close it.
#[derive(Clone)]
pub(crate) struct LiveSink(Arc<Shared>);

impl LiveSink {
    fn start(url: String, grpc: GrpcSink) -> Self {
        let (tx, rx) = sync_channel::<Item>(QUEUE);
        let (done_tx, done_rx) = sync_channel::<bool>(1);
        let shared = Arc::new(Shared {
            url,
            tx: Mutex::new(Some(tx)),
            dropped: AtomicU64::new(0),
            warned: AtomicBool::new(false),
            seen_connected: AtomicBool::new(false),
            done: Mutex::new(Some(done_rx)),
        });
        let seen = Arc::clone(&shared);
        std::thread::Builder::new()
            .name("live_viewer".into())
            .spawn(move || {
                use rerun::sink::GrpcSinkConnectionState as State;
                for item in rx {
                    match item {
                        Item::Msg(m) => grpc.send(m),
                        Item::Blueprint(b, cmd) => grpc.send_blueprint(b, cmd),
                    }
                    if matches!(grpc.status(), State::Connected) {
                        seen.seen_connected.store(true, Ordering::Relaxed);
                    }
                }
                if matches!(grpc.status(), State::Connected) {
                    // Dropping the sink flushes and closes the stream gracefully: only then
                    // has the viewer everything. It may wait on a stalled viewer; the run
                    // waits for it at most CLOSE_TIMEOUT.
                    drop(grpc);
                    let _ = done_tx.send(true);
                } else {
                    let _ = done_tx.send(false);
                    drop(grpc);
                }
            })
            .ok();
        LiveSink(shared)
    }

    fn offer(&self, item: Item) {
        let guard = self.0.tx.lock().unwrap_or_else(|p| p.into_inner());
        let Some(tx) = guard.as_ref() else { return };
        match tx.try_send(item) {
            Ok(()) => {}
            Err(TrySendError::Full(_)) => {
                self.0.dropped.fetch_add(1, Ordering::Relaxed);
                if !self.0.warned.swap(true, Ordering::Relaxed) {
                    eprintln!(
                        "warning: the viewer at {} is not keeping up (or not there); the live \
                         view skips data, the .rrd file keeps everything",
                        self.0.url
                    );
                }
            }
            Err(TrySendError::Disconnected(_)) => {}
        }
    }

    /// Messages the viewer did not get.
    pub(crate) fn dropped(&self) -> u64 {
        self.0.dropped.load(Ordering::Relaxed)
    }

    /// Stops taking messages and waits at most [`CLOSE_TIMEOUT`] for the viewer to receive
    /// what is queued (not at all when none is connected). Says what happened: a stream that
    /// did not end in time to a viewer never seen connected had no viewer.
    pub(crate) fn close(&self) -> Closed {
        drop(self.0.tx.lock().unwrap_or_else(|p| p.into_inner()).take());
        let done = self.0.done.lock().unwrap_or_else(|p| p.into_inner()).take();
        match done.map(|d| d.recv_timeout(CLOSE_TIMEOUT)) {
            Some(Ok(true)) => Closed::Delivered,
            Some(Ok(false)) => Closed::NoViewer,
            _ if !self.0.seen_connected.load(Ordering::Relaxed) => Closed::NoViewer,
            _ => Closed::TimedOut,
        }
    }

    /// The viewer's address.
    pub(crate) fn url(&self) -> &str {
        &self.0.url
    }
}

impl LogSink for LiveSink {
    fn send(&self, msg: LogMsg) {
        self.offer(Item::Msg(msg));
    }

    fn send_blueprint(&self, blueprint: Vec<LogMsg>, activation_cmd: BlueprintActivationCommand) {
        self.offer(Item::Blueprint(blueprint, activation_cmd));
    }

    fn flush_blocking(&self, _timeout: Duration) -> std::result::Result<(), SinkFlushError> {
        // Never wait for a viewer: the file sink beside this one is the record.
        Ok(())
    }
}
