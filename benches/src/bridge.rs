//! `svm bench bridge`: what running perception on another host costs. At each camera rate,
//! the same episodes run twice — all stages on one host (`config/sim.toml`), and split over
//! the two bridge stages (`config/remote-robot.toml` with `config/remote-gpu.toml` in a
//! domain of its own, joined only by Zenoh on `tcp/127.0.0.1`) — and the bench prints the
//! capture → command latency of both, the bytes per frame on the wire, and where frames were
//! dropped.
//!
//! Both halves share this machine's two cores, so the split run also pays for the encoding
//! and decoding on the same CPUs as the stages; on two hosts the workstation decodes on its
//! own.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use serde::Serialize;
use shm_types::{BridgeLink, BridgeTopic, FrameHeader, InpaintedFrame, Intrinsics, TaskFamily};
use svm_bridge::wire::{DepthCodec, FrameCodec, WireMessage};
use svm_eval::remote::{free_loopback_port, RemoteHalf};
use svm_eval::stats::percentile;
use svm_sim::{Frame, SceneSpec, World};
use svm_supervisor::{BackendChoice, StageLogs};

use crate::pipeline::{measure_aggregate, Measure, Spread};

/// What `svm bench bridge` runs.
#[derive(Clone, Debug)]
pub struct BridgeBench {
    /// The task family.
    pub family: TaskFamily,
    /// The first seed of each setup's episodes (the same seeds for both setups).
    pub seed: u64,
    /// Seconds of episodes per setup and rate.
    pub seconds: f64,
    /// Camera rates (frames per second).
    pub fps: Vec<u32>,
}

/// One setup at one camera rate.
#[derive(Clone, Debug, Serialize)]
pub struct BridgeRow {
    /// Camera frames per second.
    pub fps: u32,
    /// `one host` or `bridge`.
    pub setup: String,
    /// Episodes measured.
    pub episodes: usize,
    /// Capture → the first servo command acting on that frame's target (ms).
    pub end_to_end_ms: Spread,
    /// Frames the servo acted on, over frames captured.
    pub frames_localized: usize,
    /// Frames captured.
    pub frames_captured: u64,
    /// The bridge only: what crossed and where frames were dropped.
    pub wire: Option<WireRow>,
}

/// The bridge's side of a row.
#[derive(Clone, Debug, Serialize)]
pub struct WireRow {
    /// Inpainted frames put on the wire by the robot's bridge.
    pub frames_sent: u64,
    /// Frames the robot's bridge skipped for a newer one while it was encoding.
    pub dropped_before_sending: u64,
    /// Frames the workstation's bridge received.
    pub frames_received: u64,
    /// Sent but never received (Zenoh's `CongestionControl::Drop`, or in flight at the end).
    pub dropped_on_the_wire: u64,
    /// Received frames replaced by a newer one before the workstation published them.
    pub dropped_after_receiving: u64,
    /// Mean bytes per frame on the wire.
    pub bytes_per_frame: f64,
    /// Frames' share of the link (Mbit/s at the camera rate, for the frames sent).
    pub frame_mbit_s: f64,
    /// Median encode time per frame on the robot (ms).
    pub encode_p50_ms: f64,
    /// Median decode time per frame on the workstation (ms).
    pub decode_p50_ms: f64,
    /// Median round trip of the bridges' pings (ms).
    pub rtt_p50_ms: f64,
}

fn topic(link: &BridgeLink, name: &str) -> Option<BridgeTopic> {
    link.topics[..(link.topic_count as usize).min(link.topics.len())]
        .iter()
        .find(|t| t.name.as_str() == name)
        .copied()
}

fn config(name: &str) -> PathBuf {
    svm_paths::shipped(format!("config/{name}"))
}

fn choice(text: &str) -> Result<BackendChoice> {
    text.parse().map_err(|e: String| anyhow::anyhow!(e))
}

/// The codec alone on one family's start view: sizes and times on an otherwise idle core.
#[derive(Clone, Debug, Serialize)]
pub struct CodecRow {
    /// The task family.
    pub family: String,
    /// Bytes of the whole payload.
    pub frame_bytes: usize,
    /// Of which the depth section (lossless).
    pub depth_bytes: usize,
    /// Median encode time (ms).
    pub encode_p50_ms: f64,
    /// Median decode time (ms).
    pub decode_p50_ms: f64,
}

/// Encodes and decodes the start view of every family `reps` times with the bridge's
/// default codec (the sim camera's rendering, its depth noise included, the true gripper mask).
pub fn codec_rows(seed: u64, reps: usize) -> Result<Vec<CodecRow>> {
    let spec = SceneSpec::default_spec()?;
    let (kinematics, gripper) = svm_sim::shipped_robot()?;
    let codec = FrameCodec::default();
    let mut rows = Vec::new();
    for family in TaskFamily::ALL {
        let mut world = World::new(&spec, family, seed, kinematics.clone(), gripper.clone())?;
        let c = &spec.camera;
        let mut rendered = Frame::new(c.width, c.height, c.depth_scale_m);
        world.render(&mut rendered);
        let k = world.intrinsics;
        let mut frame = bytemuck::zeroed_box::<InpaintedFrame>();
        frame.header = FrameHeader {
            width: rendered.width,
            height: rendered.height,
            intrinsics: Intrinsics {
                fx: k.fx,
                fy: k.fy,
                cx: k.cx,
                cy: k.cy,
            },
            depth_scale_m: rendered.depth_scale_m,
            ..FrameHeader::default()
        };
        let n = frame.header.pixels();
        frame.rgb[..3 * n].copy_from_slice(&rendered.rgb[..3 * n]);
        frame.depth[..n].copy_from_slice(&rendered.depth[..n]);
        frame.mask[..n].copy_from_slice(&rendered.gripper_mask[..n]);
        let mut payload = Vec::new();
        let mut back = bytemuck::zeroed_box::<InpaintedFrame>();
        let (mut encode, mut decode) = (Vec::new(), Vec::new());
        for _ in 0..reps.max(1) {
            payload.clear();
            let t0 = Instant::now();
            frame.encode(&codec, &mut payload)?;
            encode.push(t0.elapsed().as_secs_f64() * 1e3);
            let t1 = Instant::now();
            InpaintedFrame::decode(&payload, &mut back)?;
            decode.push(t1.elapsed().as_secs_f64() * 1e3);
        }
        let mut without_depth = Vec::new();
        frame.encode(
            &FrameCodec {
                depth: DepthCodec::Omit,
                ..codec
            },
            &mut without_depth,
        )?;
        encode.sort_by(f64::total_cmp);
        decode.sort_by(f64::total_cmp);
        rows.push(CodecRow {
            family: family.name().to_string(),
            frame_bytes: payload.len(),
            depth_bytes: payload.len() - without_depth.len(),
            encode_p50_ms: percentile(&encode, 0.5),
            decode_p50_ms: percentile(&decode, 0.5),
        });
    }
    Ok(rows)
}

/// Runs the codec alone, then both setups at every rate; prints the tables; with `out`,
/// writes `bridge.json`.
pub fn run(bench: &BridgeBench, out: Option<&Path>) -> Result<Vec<BridgeRow>> {
    if bench.fps.is_empty() {
        bail!("--fps: give at least one camera rate");
    }
    let codec = codec_rows(bench.seed, 20)?;
    println!("{}", codec_markdown(&codec));
    let mut rows = Vec::new();
    for &fps in &bench.fps {
        let camera = choice(&format!("camera=sim,fps={fps}"))?;
        let what = |backends: Vec<BackendChoice>| Measure {
            family: bench.family,
            seed: bench.seed,
            seconds: bench.seconds,
            viewer: None,
            backends,
        };
        eprintln!("{fps} fps, one host:");
        let (_, local) = measure_aggregate(&config("sim.toml"), &what(vec![camera.clone()]), None)?;
        rows.push(BridgeRow {
            fps,
            setup: "one host".into(),
            episodes: local.episodes,
            end_to_end_ms: local.end_to_end_ms,
            frames_localized: local.frames_localized,
            frames_captured: local.frames_captured,
            wire: None,
        });
        eprintln!("{fps} fps, perception behind the bridge:");
        let port = free_loopback_port()?;
        let gpu = RemoteHalf::start(&config("remote-gpu.toml"), port, StageLogs::Quiet)
            .context("starting the workstation half")?;
        let mut backends = gpu.robot_backends()?;
        backends.push(camera);
        let (aggregate, remote) =
            measure_aggregate(&config("remote-robot.toml"), &what(backends), None)?;
        let gpu_side = gpu.observe(Duration::from_millis(1200))?;
        drop(gpu);
        let sent = aggregate
            .bridge_links()
            .iter()
            .filter_map(|l| topic(l, "inpainter/frame"))
            .fold((0, 0, 0, 0.0f64), |(m, b, d, t), x| {
                (
                    m + x.messages,
                    b + x.wire_bytes,
                    d + x.dropped,
                    t.max(f64::from(x.codec_p50_us)),
                )
            });
        let rtt = aggregate
            .bridge_links()
            .last()
            .map_or(f64::NAN, |l| f64::from(l.rtt_p50_us) * 1e-3);
        let received = gpu_side
            .links
            .first()
            .and_then(|l| l.topics.iter().find(|t| t.topic == "inpainter/frame"))
            .context("the workstation's bridge reported no received frames")?;
        let bytes_per_frame = sent.1 as f64 / sent.0.max(1) as f64;
        rows.push(BridgeRow {
            fps,
            setup: "bridge".into(),
            episodes: remote.episodes,
            end_to_end_ms: remote.end_to_end_ms,
            frames_localized: remote.frames_localized,
            frames_captured: remote.frames_captured,
            wire: Some(WireRow {
                frames_sent: sent.0,
                dropped_before_sending: sent.2,
                frames_received: received.messages + received.refused,
                dropped_on_the_wire: sent.0.saturating_sub(received.messages + received.refused),
                dropped_after_receiving: received.dropped,
                bytes_per_frame,
                frame_mbit_s: bytes_per_frame * 8.0 * f64::from(fps) * 1e-6,
                encode_p50_ms: sent.3 * 1e-3,
                decode_p50_ms: f64::from(received.codec_p50_us) * 1e-3,
                rtt_p50_ms: rtt,
            }),
        });
    }
    println!("{}", markdown(&rows));
    if let Some(dir) = out {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let path = dir.join("bridge.json");
        let json = serde_json::json!({ "codec": codec, "pipelines": rows });
        std::fs::write(&path, serde_json::to_string_pretty(&json)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(rows)
}

/// The codec table.
pub fn codec_markdown(rows: &[CodecRow]) -> String {
    let mut s = String::from(
        "| family start view | KB / frame | of which depth | encode p50 ms | decode p50 ms |\n|---|---:|---:|---:|---:|\n",
    );
    for r in rows {
        s.push_str(&format!(
            "| {} | {:.1} | {:.1} | {:.2} | {:.2} |\n",
            r.family,
            r.frame_bytes as f64 / 1e3,
            r.depth_bytes as f64 / 1e3,
            r.encode_p50_ms,
            r.decode_p50_ms
        ));
    }
    s
}

/// The Markdown tables: latency per setup with the bridge's added latency, then the wire.
pub fn markdown(rows: &[BridgeRow]) -> String {
    let mut s = String::from(
        "| fps | setup | episodes | capture → command p50 ms | p99 ms | added p50 ms | frames acted on / captured |\n|---:|---|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        let added = rows
            .iter()
            .find(|l| l.fps == r.fps && l.wire.is_none())
            .filter(|_| r.wire.is_some())
            .map_or(String::from("—"), |l| {
                format!("{:+.1}", r.end_to_end_ms.p50 - l.end_to_end_ms.p50)
            });
        s.push_str(&format!(
            "| {} | {} | {} | {:.1} | {:.1} | {added} | {} / {} |\n",
            r.fps,
            r.setup,
            r.episodes,
            r.end_to_end_ms.p50,
            r.end_to_end_ms.p99,
            r.frames_localized,
            r.frames_captured
        ));
    }
    s.push_str(
        "\n| fps | KB / frame | Mbit/s | sent | dropped before sending | on the wire | after receiving | encode p50 ms | decode p50 ms | ping RTT p50 ms |\n|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        if let Some(w) = &r.wire {
            s.push_str(&format!(
                "| {} | {:.1} | {:.1} | {} | {} | {} | {} | {:.2} | {:.2} | {:.2} |\n",
                r.fps,
                w.bytes_per_frame / 1e3,
                w.frame_mbit_s,
                w.frames_sent,
                w.dropped_before_sending,
                w.dropped_on_the_wire,
                w.dropped_after_receiving,
                w.encode_p50_ms,
                w.decode_p50_ms,
                w.rtt_p50_ms
            ));
        }
    }
    s
}
