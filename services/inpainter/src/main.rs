//! `svm-inpainter`: the inpainter stage. Backend `passthrough`: the frame unchanged, with the
//! coarse gripper mask attached for the lifter.

use anyhow::{bail, Context, Result};
use clap::Parser;
use shm_types::{monotonic_ns, InpaintedFrame, RgbdFrame, RobotState};
use svm_inpainter::mask::{GripperMask, MaskConfig};
use svm_stage::{Flow, Stage, StageConfig, Wake};

#[derive(Parser)]
#[command(name = "svm-inpainter", about = "SVM inpainter stage")]
struct Args {
    /// Backend: `passthrough`.
    #[arg(long, default_value = "passthrough")]
    backend: String,
    #[arg(long, default_value = "svm")]
    prefix: String,
    #[arg(long, default_value = "")]
    domain: String,
}

fn main() {
    svm_stage::init_tracing();
    if let Err(e) = run(Args::parse()) {
        tracing::error!("{e:#}");
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn run(args: Args) -> Result<()> {
    if args.backend != "passthrough" {
        bail!(
            "unknown inpainter backend `{}`; available: passthrough",
            args.backend
        );
    }
    let mut config = StageConfig::new("inpainter", &args.backend);
    config.prefix = args.prefix;
    config.domain = args.domain;
    let mut stage = Stage::start(config).context("inpainter stage")?;
    let names = stage.names().clone();
    let frames = stage.input::<RgbdFrame>(&names.camera_rgbd())?;
    let states = stage.input::<RobotState>(&names.robot_state())?;
    let mut out = stage.output::<InpaintedFrame>(&names.inpainter_frame())?;
    let mut masks: Option<(u32, u32, GripperMask)> = None;
    let mask_config = MaskConfig::default();
    let mut gripper = 0.0;
    let mut failure = None;
    stage.run(
        &[frames.listener(), states.listener()],
        &[],
        |wake, stats| {
            let result = (|| -> Result<()> {
                match wake {
                    Wake::Input(1) => {
                        if let Some(s) = states.latest()? {
                            gripper = s.position[8];
                        }
                    }
                    Wake::Input(_) => {
                        let Some(frame) = frames.latest()? else {
                            return Ok(());
                        };
                        let started = std::time::Instant::now();
                        let h = frame.header;
                        let (w, hh) = (h.width, h.height);
                        if masks
                            .as_ref()
                            .is_none_or(|(mw, mh, _)| (*mw, *mh) != (w, hh))
                        {
                            masks = Some((
                                w,
                                hh,
                                GripperMask::new(&mask_config, w as usize, hh as usize),
                            ));
                        }
                        let Some((_, _, m)) = masks.as_ref() else {
                            return Ok(());
                        };
                        let mask = m.for_gripper(gripper);
                        let n = h.pixels();
                        out.publish(|o| {
                            o.header = h;
                            o.rgb[..3 * n].copy_from_slice(&frame.rgb[..3 * n]);
                            o.depth[..n].copy_from_slice(&frame.depth[..n]);
                            o.mask[..n].copy_from_slice(&mask[..n]);
                            o.inpainted = 0;
                            o.header.trace.inpainted_ns = monotonic_ns();
                        })?;
                        stats.dropped = frames.skipped();
                        stats.record(h.sequence, started.elapsed());
                    }
                    Wake::Tick(_) => {}
                }
                Ok(())
            })();
            match result {
                Ok(()) => Flow::Continue,
                Err(e) => {
                    failure = Some(e);
                    Flow::Stop
                }
            }
        },
    )?;
    match failure {
        Some(e) => Err(e),
        None => Ok(()),
    }
}
