//! `svm-bridge`: the bridge stage — the topics a remote stage needs, between this host's
//! iceoryx2 domain and a peer bridge's over Zenoh (TCP, explicit endpoints, no scouting).

use anyhow::{bail, Context, Result};
use clap::Parser;
use svm_bridge::link::{check_key, Endpoint};
use svm_bridge::node::{BridgeConfig, BridgeStage};
use svm_bridge::topics::routes;
use svm_bridge::wire::{ColourCodec, DepthCodec, FrameCodec};
use svm_stage::{Stage, StageArgs, StartMode};

#[derive(Parser)]
#[command(
    name = "svm-bridge",
    about = "SVM bridge stage: pipeline topics between two hosts over Zenoh"
)]
struct Args {
    /// Backend: `zenoh`.
    #[arg(long, default_value = "zenoh")]
    backend: String,
    /// Accept the peer bridge on this endpoint (tcp/HOST:PORT), e.g. tcp/127.0.0.1:7447.
    #[arg(long)]
    listen: Option<String>,
    /// Connect to the peer bridge there (tcp/HOST:PORT), retrying for as long as this runs.
    #[arg(long)]
    connect: Option<String>,
    /// The key root both bridges share: topics travel as KEY/TOPIC. Two pipelines on one
    /// Zenoh network need two keys.
    #[arg(long, default_value = "svm")]
    key: String,
    /// Topics from this host to the peer (comma-separated, under the pipeline's prefix).
    #[arg(long, value_delimiter = ',')]
    send: Vec<String>,
    /// Topics from the peer published on this host.
    #[arg(long, value_delimiter = ',')]
    receive: Vec<String>,
    /// Colour of frames on the wire: jpeg or raw.
    #[arg(long, default_value = "jpeg")]
    colour: String,
    /// JPEG quality (1–100).
    #[arg(long, default_value_t = 90, value_parser = clap::value_parser!(u8).range(1..=100))]
    jpeg_quality: u8,
    /// Depth of frames on the wire: zstd (lossless) or none (for remote stages that read
    /// colour only).
    #[arg(long, default_value = "zstd")]
    depth: String,
    /// zstd level of depth (1–19).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(i32).range(1..=19))]
    zstd_level: i32,
    #[command(flatten)]
    stage: StageArgs,
}

fn main() {
    svm_stage::main(run)
}

fn codec(args: &Args) -> Result<FrameCodec> {
    let colour = match args.colour.as_str() {
        "jpeg" => ColourCodec::Jpeg {
            quality: args.jpeg_quality,
        },
        "raw" => ColourCodec::Raw,
        other => bail!("--colour `{other}`: expected jpeg or raw"),
    };
    let depth = match args.depth.as_str() {
        "zstd" => DepthCodec::Zstd {
            level: args.zstd_level,
        },
        "none" => DepthCodec::Omit,
        other => bail!("--depth `{other}`: expected zstd or none"),
    };
    Ok(FrameCodec { colour, depth })
}

fn run(args: Args) -> Result<()> {
    if args.backend != "zenoh" {
        bail!(
            "unknown bridge backend `{}`; available: zenoh",
            args.backend
        );
    }
    if args.stage.start == StartMode::Standby {
        bail!("a bridge is not hot-swapped: it holds the link to its peer (no --start standby)");
    }
    let config = BridgeConfig {
        endpoint: Endpoint::from_flags(args.listen.as_deref(), args.connect.as_deref())?,
        key: {
            check_key(&args.key)?;
            args.key.clone()
        },
        routes: routes(&args.send, &args.receive)?,
        codec: codec(&args)?,
    };
    if config.routes.is_empty() {
        bail!("nothing to bridge: give --send and/or --receive topics");
    }
    let mut stage =
        Stage::start(args.stage.config("bridge", &args.backend)).context("bridge stage")?;
    let (mut bridge, wakes) = BridgeStage::open(&stage, &config)?;
    stage.run_node(&mut bridge, &wakes)?;
    Ok(())
}
