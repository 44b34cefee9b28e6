//! Live viewing through the built binary: a short training streamed with `--connect` into a
//! real rerun gRPC receiver (the message proxy a viewer hosts, from the rerun crate), decoded
//! and compared with the `.rrd` written beside it; an absent viewer changes nothing.

mod common;

use std::collections::BTreeMap;
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use re_log_channel::{DataSourceMessage, SmartMessagePayload};
use rerun::StoreKind;
use rerun::external::re_grpc_server;
use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};

fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Rows per entity of the recording store, and whether a blueprint arrived, from messages.
#[derive(Debug, Default, PartialEq)]
struct Seen {
    rows: BTreeMap<String, usize>,
    blueprint_chunks: usize,
    blueprint_activated: bool,
}

impl Seen {
    fn add(&mut self, msg: LogMsg) {
        match msg {
            LogMsg::ArrowMsg(store, arrow) => {
                let chunk = Chunk::from_arrow_msg(&arrow).unwrap();
                match store.kind() {
                    StoreKind::Recording => {
                        *self
                            .rows
                            .entry(chunk.entity_path().to_string())
                            .or_default() += chunk.num_rows()
                    }
                    StoreKind::Blueprint => self.blueprint_chunks += 1,
                }
            }
            LogMsg::BlueprintActivationCommand(cmd) => self.blueprint_activated |= cmd.make_active,
            LogMsg::SetStoreInfo(_) => {}
        }
    }
}

fn decode_file(path: &Path) -> Seen {
    let mut seen = Seen::default();
    let file = std::io::BufReader::new(std::fs::File::open(path).unwrap());
    for msg in DecoderApp::decode_eager(file).expect("valid rrd") {
        seen.add(msg.expect("message decodes"));
    }
    seen
}

/// Waits for the process, killing it (and failing) if it hangs.
fn finish(mut child: Child, what: &str) -> std::process::ExitStatus {
    let deadline = Instant::now() + Duration::from_secs(300);
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            return status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            panic!("{what}: still running after 300 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// Waits until something accepts connections at `addr` (the receiver's server starts on a
/// runtime thread; a run started before it listens may end before its client's retries
/// reach it).
fn wait_listening(addr: SocketAddr) {
    let deadline = Instant::now() + Duration::from_secs(30);
    while TcpStream::connect_timeout(&addr, Duration::from_millis(200)).is_err() {
        assert!(
            Instant::now() < deadline,
            "the receiver at {addr} never listened"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// A short training streamed to `connect`; its stderr goes to `stderr` (read on failure).
fn short_run(out: &Path, connect: &str, stderr: &Path) -> Child {
    let mut args: Vec<String> = [
        "-q",
        "run",
        "static_circle",
        "--steps",
        "4096",
        "--out",
        out.to_str().unwrap(),
        "--connect",
        connect,
        "--set",
        "ppo.eval_every=2048",
        "--set",
        "ppo.eval_episodes=8",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.extend(common::short_set_args().iter().map(|s| s.to_string()));
    Command::new(env!("CARGO_BIN_EXE_workbench"))
        .args(&args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(stderr).unwrap())
        .spawn()
        .expect("binary starts")
}

#[test]
fn a_training_streams_into_a_grpc_receiver_and_still_writes_its_rrd() {
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()
        .unwrap();
    let port = free_port();
    let addr = SocketAddr::from(([127, 0, 0, 1], port));
    let (stop, shutdown) = re_grpc_server::shutdown::shutdown();
    let (rx, _proxy) = {
        let _guard = runtime.enter();
        re_grpc_server::spawn_with_recv(addr, re_grpc_server::ServerOptions::default(), shutdown)
    };

    wait_listening(addr);

    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let log = dir.path().join("stderr.txt");
    let child = short_run(&out, &format!("rerun+http://127.0.0.1:{port}/proxy"), &log);
    let status = finish(child, "run with --connect");
    let stderr = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(status.success(), "run failed: {status}\n{stderr}");

    // Everything sent has reached the proxy once the process has exited (it waits for the
    // viewer to take its queue); drain what the receiver holds.
    let mut live = Seen::default();
    let mut last = Instant::now();
    while last.elapsed() < Duration::from_secs(3) {
        match rx.recv_timeout(Duration::from_millis(200)) {
            Ok(msg) => {
                last = Instant::now();
                if let SmartMessagePayload::Msg(DataSourceMessage::LogMsg(m)) = msg.payload {
                    live.add(m);
                }
            }
            Err(_) => continue,
        }
    }
    stop.stop();

    let file = decode_file(&out.join("run.rrd"));
    assert!(
        live.blueprint_activated && live.blueprint_chunks > 0,
        "{live:?}\nthe run's stderr:\n{stderr}"
    );
    for entity in [
        "/train/episode_return_mean",
        "/validation/success_rate",
        "/map/goal/region",
        "/map/test_paths/successes",
        "/map/ownship",
        "/about",
    ] {
        assert!(
            live.rows.get(entity).is_some_and(|&n| n > 0),
            "{entity} did not arrive; got {:?}\nthe run's stderr:\n{stderr}",
            live.rows.keys().collect::<Vec<_>>()
        );
    }
    // The viewer got what the file holds, row for row (nothing was dropped on loopback).
    assert_eq!(live.rows, file.rows);
    assert_eq!(live.blueprint_chunks, file.blueprint_chunks);
}

#[test]
fn an_absent_viewer_neither_stops_nor_fails_a_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let log = dir.path().join("stderr.txt");
    // Nothing listens on this port.
    let child = short_run(
        &out,
        &format!("rerun+http://127.0.0.1:{}/proxy", free_port()),
        &log,
    );
    let status = finish(child, "run with an absent viewer");
    let stderr = std::fs::read_to_string(&log).unwrap_or_default();
    assert!(status.success(), "run failed: {status}\n{stderr}");
    assert!(stderr.contains("was not connected at the end"), "{stderr}");
    let file = decode_file(&out.join("run.rrd"));
    for entity in ["/train/episode_return_mean", "/map/ownship"] {
        assert!(
            file.rows.get(entity).is_some_and(|&n| n > 0),
            "{entity} missing from run.rrd: {:?}",
            file.rows.keys().collect::<Vec<_>>()
        );
    }
    let summary = std::fs::read_to_string(out.join("run_summary.json")).unwrap();
    assert!(summary.contains("\"completed\""), "{summary}");
}

#[test]
fn a_malformed_viewer_address_is_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    for url in [
        "not a url",
        "http://127.0.0.1:9876",
        "rerun+http://127.0.0.1:9876/catalog",
    ] {
        let o = common::workbench(&[
            "run",
            "static_circle",
            "--out",
            out.to_str().unwrap(),
            "--connect",
            url,
        ]);
        assert_eq!(o.status.code(), Some(2), "{url}: {}", common::stderr(&o));
        assert!(
            common::stderr(&o).contains("--connect"),
            "{}",
            common::stderr(&o)
        );
        assert!(!out.exists(), "{url}: the run folder was created");
    }
}
