//! `svm-bench-transport-peer`: the receiving side of `svm bench transport`, started by it
//! once per transport, size and mode; prints one JSON line with the latencies it measured.

use anyhow::Result;
use clap::Parser;

#[derive(Parser)]
#[command(
    name = "svm-bench-transport-peer",
    about = "Receiving side of svm bench transport"
)]
struct Args {
    /// iceoryx2, uds or tcp.
    #[arg(long)]
    transport: String,
    /// handoff (the header read) or read (every byte read).
    #[arg(long)]
    mode: svm_bench::transport::Mode,
    /// event (blocked until woken) or poll (already awake).
    #[arg(long)]
    wait: svm_bench::transport::Wait,
    /// Payload bytes per message.
    #[arg(long)]
    size: usize,
    /// Messages to receive.
    #[arg(long)]
    messages: usize,
    /// The measurement's tag (iceoryx2 domain and service names).
    #[arg(long)]
    tag: String,
    /// The socket's address (uds: a path; tcp: 127.0.0.1:PORT).
    #[arg(long, default_value = "")]
    address: String,
}

fn main() -> Result<()> {
    let a = Args::parse();
    svm_bench::transport::peer(&svm_bench::transport::PeerOptions {
        transport: a.transport,
        mode: a.mode,
        wait: a.wait,
        size: a.size,
        messages: a.messages,
        tag: a.tag,
        address: a.address,
    })
}
