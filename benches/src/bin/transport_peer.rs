//! `svm-bench-transport-peer`: the receiving side of `svm bench transport`, started by it
//! once per transport and size; prints one JSON line with the latencies it measured.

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
    svm_bench::transport::peer(&a.transport, a.size, a.messages, &a.tag, &a.address)
}
