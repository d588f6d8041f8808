//! `svm`: the SVM command-line interface.
//!
//! `svm up/down/status/run` operate the multi-process pipeline; `svm sim …` looks at the
//! simulated world; `svm bench …` measures it.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, Context, Result};
use clap::{Parser, Subcommand};
use svm::episode::{run_episode, EpisodeOptions, Method};
use svm::pipeline::{ExtraArgs, Pipeline, PipelineConfig, StageLogs};
use svm::supervisor::{pidfile, request, response_rows, swap_request};
use svm_kinematics::StretchKinematics;
use svm_sim::export;
use svm_sim::{Frame, GripperModel, SceneSpec, TaskFamily, World};

#[derive(Parser)]
#[command(
    name = "svm",
    version,
    about = "Servoing with Vision Models on a Stretch RE2"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Start every stage of a pipeline config as child processes; Ctrl-C or `svm down` stops them.
    Up {
        /// Pipeline config (TOML); default: config/sim.toml.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Scene of the simulated robot.
        #[arg(long, default_value = "light-button")]
        task: String,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Stop a pipeline started by `svm up` (asks its supervisor over iceoryx2).
    Down {
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Per stage: name, backend, pid, state, restarts, the supervisor's last event, message
    /// rate and processing time.
    Status {
        #[arg(long)]
        config: Option<PathBuf>,
        #[arg(long)]
        json: bool,
    },
    /// Hot-swap a stage of a running pipeline, make-before-break: the new instance warms up
    /// on live inputs without publishing, then takes over; if it fails, the old one keeps
    /// running.
    Swap {
        /// camera, inpainter, perception or lifter.
        stage: String,
        /// The new backend, e.g. `passthrough` or `tracker:klt`.
        backend: String,
        /// `key=value`: the stage's `--key value` (replaced or added), or one of its `files`.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        settings: Vec<String>,
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Record an episode: every camera frame (PNG, 16-bit PNG depth) and robot state with
    /// its stamps and intrinsics, for the camera's `replay` backend.
    Record {
        #[command(flatten)]
        episode: EpisodeArgs,
        /// The recording folder (the episode picture goes there too).
        #[arg(long)]
        out: PathBuf,
    },
    /// One episode end to end; prints a JSON result and writes a picture of the episode.
    Run {
        #[command(flatten)]
        episode: EpisodeArgs,
        #[arg(long, default_value = "out/run")]
        out: PathBuf,
    },
    /// Tasks × methods × N seeded episodes through the real pipeline: the paper's Table I in
    /// table.md and on stdout, results.json (one entry per episode), a picture of every failed
    /// episode in pictures/.
    Eval(EvalArgs),
    /// Look at the simulated world.
    #[command(subcommand)]
    Sim(SimCommand),
    /// Benchmarks that print numbers and ratios.
    #[command(subcommand)]
    Bench(BenchCommand),
}

/// What one episode runs (`svm run`, `svm record`).
#[derive(clap::Args)]
struct EpisodeArgs {
    #[arg(long)]
    config: Option<PathBuf>,
    #[arg(long)]
    task: String,
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// svm, svm-no-inpaint or open-loop.
    #[arg(long, default_value = "svm")]
    method: String,
    #[arg(long)]
    scenes: Option<PathBuf>,
    #[arg(long, default_value_t = 90.0)]
    timeout_s: f64,
    /// Forward the stages' and the supervisor's logs to stderr.
    #[arg(long)]
    verbose: bool,
    /// Inject a fault during the servo phase (repeatable): kill:STAGE@SECONDS (SIGKILL),
    /// hang:STAGE@SECONDS (SIGSTOP) or swap:STAGE=BACKEND[,key=value…]@SECONDS, seconds after
    /// the servo phase began. The result's `faults` and `safety` say what followed.
    #[arg(long = "fault", value_name = "FAULT")]
    faults: Vec<svm::faults::Fault>,
}

#[derive(Subcommand)]
enum SimCommand {
    /// Render the wrist camera of a scene: rgb.png, depth.png (16-bit), mask.png, meta.json.
    Render {
        /// Task family (knob-cabinet, knob-drawer, handle-cabinet, light-button, book-push,
        /// toggle-switch) or `all` for one sub-folder per family plus overview.png.
        #[arg(long)]
        task: String,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Joint values as JSON (inline, or a file path): URDF joint names, `wrist_extension`,
        /// `base_x`, `base_y`, `base_theta`. Joints not given keep the family's start pose.
        #[arg(long)]
        joints: Option<String>,
        /// Scene-distribution spec (TOML); default: the shipped config/scenes/default.toml.
        #[arg(long)]
        scenes: Option<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Labelled detector training images of all six families from varied viewpoints, rendered
    /// without the gripper: images/*.png, labels/*.txt (YOLO), classes.txt, index.json.
    Dataset {
        /// Number of images (the families take turns).
        #[arg(long, default_value_t = 2000)]
        n: usize,
        /// First scene seed; the default keeps training scenes apart from evaluation seeds.
        #[arg(long, default_value_t = 1_000_000)]
        seed: u64,
        /// Labels to box, comma-separated, in class-id order.
        #[arg(long, default_value = "knob,handle")]
        classes: String,
        #[arg(long)]
        scenes: Option<PathBuf>,
        #[arg(long)]
        out: PathBuf,
    },
    /// Forward kinematics of any URDF link: prints {"frame", "base_from_frame"}.
    Fk {
        /// URDF joint names to values as JSON (inline or a file path); missing joints are 0.
        #[arg(long, default_value = "{}")]
        joints: String,
        /// URDF link name, e.g. gripper_camera_color_optical_frame.
        #[arg(long)]
        frame: String,
    },
}

#[derive(Subcommand)]
enum BenchCommand {
    /// Wrist-camera render time per 640x480 frame, per family.
    Render {
        /// Frames per family.
        #[arg(long, default_value_t = 60)]
        frames: usize,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Write render.json here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// One frame from one process to another: iceoryx2 against a Unix domain socket and TCP
    /// on loopback, from 64 B to a 1280x720 RGB-D frame; p50/p99/max latency, throughput and
    /// the ratio to iceoryx2.
    Transport {
        /// A few seconds instead of a minute (fewer messages per size).
        #[arg(long)]
        quick: bool,
        /// Write transport.json and transport.png here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// The full sim pipeline running episodes of a clicked-target task: per-stage processing
    /// time, capture→command latency from the commands' traces, servo period and jitter,
    /// frames dropped, CPU per process.
    Pipeline {
        /// Seconds of episodes to measure (episodes run back to back until reached).
        #[arg(long, default_value_t = 30.0)]
        seconds: f64,
        #[arg(long, default_value = "light-button")]
        task: String,
        /// Seed of the first episode (the next ones count up).
        #[arg(long, default_value_t = 100)]
        seed: u64,
        #[arg(long)]
        config: Option<PathBuf>,
        /// Write pipeline.json and the plots here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// The detector on the same approach views three ways — raw (gripper in view),
    /// inpainted, and rendered without the robot — hit rate of the chosen box per task, and
    /// inference time per frame.
    Detector {
        /// Detector file; default: the shipped config/detectors/sim.toml.
        #[arg(long)]
        detector: Option<PathBuf>,
        /// Comma-separated families.
        #[arg(long, default_value = "knob-cabinet,knob-drawer,handle-cabinet")]
        tasks: String,
        /// First seed (fresh scenes: the detector trained on seeds from 1 000 000).
        #[arg(long, default_value_t = 300)]
        seed: u64,
        /// Approaches (scenes) per task.
        #[arg(long, default_value_t = 10)]
        episodes: u64,
        /// Views per approach.
        #[arg(long, default_value_t = 12)]
        views: usize,
        #[arg(long)]
        scenes: Option<PathBuf>,
        /// Write detector.json here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// What a hot swap and a restart cost the running pipeline: per event (none, inpainter
    /// and perception swaps, inpainter and perception restarts), the longest gap in
    /// perception/pixel and robot/command and the servo's missed control periods.
    Swap {
        #[arg(long, default_value = "book-push")]
        task: String,
        #[arg(long, default_value_t = 2)]
        seed: u64,
        #[arg(long)]
        config: Option<PathBuf>,
        /// Write swap.json here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// The receiving side of `svm bench transport` (started by it).
    #[command(hide = true)]
    TransportPeer {
        #[arg(long)]
        transport: String,
        #[arg(long)]
        size: usize,
        #[arg(long)]
        messages: usize,
        #[arg(long)]
        tag: String,
        #[arg(long, default_value = "")]
        address: String,
    },
}

fn main() {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Up { config, task, seed } => up(config, &task, seed),
        Command::Down { config } => down(config),
        Command::Status { config, json } => status(config, json),
        Command::Swap {
            stage,
            backend,
            settings,
            config,
        } => swap(config, &stage, &backend, &settings),
        Command::Run { episode, out } => run(episode, out, None),
        Command::Record { episode, out } => run(episode, out.clone(), Some(out)),
        Command::Eval(args) => eval(args),
        Command::Sim(SimCommand::Render {
            task,
            seed,
            joints,
            scenes,
            out,
        }) => sim_render(&task, seed, joints.as_deref(), scenes.as_deref(), &out),
        Command::Sim(SimCommand::Fk { joints, frame }) => sim_fk(&joints, &frame),
        Command::Sim(SimCommand::Dataset {
            n,
            seed,
            classes,
            scenes,
            out,
        }) => sim_dataset(n, seed, &classes, scenes.as_deref(), &out),
        Command::Bench(BenchCommand::Detector {
            detector,
            tasks,
            seed,
            episodes,
            views,
            scenes,
            out,
        }) => bench_detector(
            &detector.unwrap_or_else(|| {
                svm::episode::default_config()
                    .with_file_name("detectors")
                    .join("sim.toml")
            }),
            &tasks,
            seed..seed + episodes,
            views,
            scenes.as_deref(),
            out.as_deref(),
        ),
        Command::Bench(BenchCommand::Render { frames, seed, out }) => {
            bench_render(frames, seed, out.as_deref())
        }
        Command::Bench(BenchCommand::Transport { quick, out }) => {
            bench_transport(quick, out.as_deref())
        }
        Command::Bench(BenchCommand::Pipeline {
            seconds,
            task,
            seed,
            config,
            out,
        }) => bench_pipeline(seconds, &task, seed, config, out.as_deref()),
        Command::Bench(BenchCommand::Swap {
            task,
            seed,
            config,
            out,
        }) => bench_swap(&task, seed, config, out.as_deref()),
        Command::Bench(BenchCommand::TransportPeer {
            transport,
            size,
            messages,
            tag,
            address,
        }) => svm::bench_transport::peer(&transport, size, messages, &tag, &address),
    };
    if let Err(e) = result {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn pipeline_config(path: Option<PathBuf>) -> Result<(PathBuf, PipelineConfig)> {
    let path = path.unwrap_or_else(svm::episode::default_config);
    let config = PipelineConfig::load(&path)?;
    Ok((path, config))
}

fn up(config: Option<PathBuf>, task: &str, seed: u64) -> Result<()> {
    let family: TaskFamily = task.parse()?;
    let (path, config) = pipeline_config(config)?;
    let prefix = config.pipeline.prefix.clone();
    let pid_path = pidfile(&prefix);
    if let Ok(text) = std::fs::read_to_string(&pid_path) {
        let pid: i32 = text.trim().parse().unwrap_or(0);
        // SAFETY: signal 0 only checks that the process exists.
        if pid > 0 && unsafe { libc::kill(pid, 0) } == 0 {
            bail!(
                "a pipeline with prefix `{prefix}` already runs (supervisor pid {pid}, {})",
                pid_path.display()
            );
        }
    }
    let stop = Arc::new(std::sync::atomic::AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, stop.clone()).context("installing signal handlers")?;
    }
    let mut extra = ExtraArgs::new();
    extra.insert(
        "robot".into(),
        vec![
            "--task".into(),
            family.name().into(),
            "--seed".into(),
            seed.to_string(),
        ],
    );
    let mut pipeline = Pipeline::start(&config, &config.endpoint(), &extra, StageLogs::Forward)?;
    pipeline.wait_ready(std::time::Duration::from_secs_f64(
        config.pipeline.startup_timeout_s,
    ))?;
    std::fs::write(&pid_path, std::process::id().to_string())
        .with_context(|| format!("cannot write {}", pid_path.display()))?;
    eprintln!(
        "svm: pipeline `{prefix}` up from {} ({} stages); Ctrl-C or `svm down` stops it",
        path.display(),
        config.stages.len()
    );
    for s in pipeline.report() {
        eprintln!("svm:   {:<10} {:<14} pid {}", s.name, s.backend, s.pid);
    }
    // The supervisor thread restarts, swaps and logs; this one waits for a stop.
    while !stop.load(std::sync::atomic::Ordering::Relaxed) && pipeline.is_running() {
        let _ = pipeline.next_event(std::time::Duration::from_millis(200));
    }
    eprintln!("svm: stopping the pipeline");
    pipeline.stop();
    svm::pipeline::remove_domain_if_unused(&config.endpoint());
    let _ = std::fs::remove_file(&pid_path);
    Ok(())
}

fn down(config: Option<PathBuf>) -> Result<()> {
    let (_, config) = pipeline_config(config)?;
    let prefix = config.pipeline.prefix.clone();
    let stop = shm_types::ControlRequest {
        kind: shm_types::CONTROL_STOP,
        ..Default::default()
    };
    let response = request(&config.endpoint(), &stop, std::time::Duration::from_secs(5))?;
    let pid = response.supervisor_pid;
    let pid_path = pidfile(&prefix);
    // The supervisor stops every stage (up to 5 s each for SIGTERM), removes its pidfile and
    // exits (or is a zombie until its parent reaps it).
    for _ in 0..150 {
        if !pid_path.exists() || !process_running(pid) {
            println!("pipeline `{prefix}` is down");
            return Ok(());
        }
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    bail!("the supervisor (pid {pid}) did not stop within 15 s")
}

/// Whether `pid` runs (a zombie has ended).
fn process_running(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(stat) => stat
            .rfind(')')
            .and_then(|i| stat[i + 1..].split_whitespace().next())
            .is_some_and(|state| state != "Z" && state != "X"),
        Err(_) => false,
    }
}

fn swap(config: Option<PathBuf>, stage: &str, backend: &str, settings: &[String]) -> Result<()> {
    let (_, config) = pipeline_config(config)?;
    let index = config.stages.iter().position(|s| s.name == stage);
    let warmup = config
        .supervision(index.unwrap_or(usize::MAX))
        .warmup_timeout_s;
    let swap = swap_request(stage, backend, settings).map_err(|e| anyhow::anyhow!(e))?;
    let response = request(
        &config.endpoint(),
        &swap,
        std::time::Duration::from_secs_f64(warmup + 15.0),
    )?;
    if response.ok != 1 {
        bail!(
            "swap of `{stage}` refused or failed: {}",
            response.message.as_str()
        );
    }
    println!("{}", response.message.as_str());
    Ok(())
}

fn status(config: Option<PathBuf>, json: bool) -> Result<()> {
    let (_, config) = pipeline_config(config)?;
    let mut stages =
        svm::status::observe(&config.endpoint(), std::time::Duration::from_millis(1200))?;
    let ask = shm_types::ControlRequest {
        kind: shm_types::CONTROL_STATUS,
        ..Default::default()
    };
    let supervised = request(&config.endpoint(), &ask, std::time::Duration::from_secs(2));
    let supervisor_note = match &supervised {
        Ok(r) => {
            svm::status::merge(&mut stages, &response_rows(r));
            format!("supervisor pid {}", r.supervisor_pid)
        }
        Err(e) => format!("{e:#}"),
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&stages)?);
        return Ok(());
    }
    if stages.is_empty() {
        println!(
            "no stage of pipeline `{}` is sending heartbeats; {supervisor_note}",
            config.pipeline.prefix
        );
        return Ok(());
    }
    println!("pipeline `{}`: {supervisor_note}", config.pipeline.prefix);
    println!(
        "{:<11} {:<14} {:>8} {:<11} {:>8} {:>8} {:>9} {:>9} {:>8}",
        "stage", "backend", "pid", "state", "restarts", "rate Hz", "p50 µs", "p99 µs", "dropped"
    );
    for s in &stages {
        let state = match &s.supervision {
            Some(sup) if sup != "running" => sup.clone(),
            _ => s.state.clone(),
        };
        println!(
            "{:<11} {:<14} {:>8} {:<11} {:>8} {:>8.1} {:>9.0} {:>9.0} {:>8}",
            s.name,
            s.backend,
            s.pid,
            state,
            s.restarts,
            s.rate_hz,
            s.processing_p50_us,
            s.processing_p99_us,
            s.dropped
        );
    }
    let events: Vec<String> = stages
        .iter()
        .filter_map(|s| s.last_event.clone())
        .filter(|e| !e.is_empty() && !e.contains(": started `"))
        .collect();
    if !events.is_empty() {
        println!("last supervision events:");
        for e in events {
            println!("  {e}");
        }
    }
    Ok(())
}

fn run(episode: EpisodeArgs, out: PathBuf, record: Option<PathBuf>) -> Result<()> {
    let EpisodeArgs {
        config,
        task,
        seed,
        method,
        scenes,
        timeout_s,
        verbose,
        faults,
    } = episode;
    let family: TaskFamily = task.parse()?;
    let method: Method = method.parse().map_err(|e: String| anyhow::anyhow!(e))?;
    let (config, _) = pipeline_config(config)?;
    let options = EpisodeOptions {
        config,
        scenes,
        task: family,
        seed,
        method,
        out,
        timeout_s,
        log_stages: if verbose {
            StageLogs::Forward
        } else {
            StageLogs::Quiet
        },
        faults,
        record,
        telemetry: false,
    };
    let result = run_episode(&options)?;
    println!("{}", serde_json::to_string_pretty(&result)?);
    eprintln!("picture: {}", result.picture.display());
    Ok(())
}

/// What `svm eval` runs.
#[derive(clap::Args)]
struct EvalArgs {
    #[arg(long)]
    config: Option<PathBuf>,
    /// Comma-separated families, or `all`.
    #[arg(long, default_value = "all")]
    tasks: String,
    /// Comma-separated methods (svm, svm-no-inpaint, open-loop), or `all`.
    #[arg(long, default_value = "all")]
    methods: String,
    /// Episodes per task and method.
    #[arg(long, default_value_t = 10)]
    episodes: u64,
    /// Episode i of every cell uses seed S + i.
    #[arg(long, default_value_t = 100)]
    seed: u64,
    /// Scene-distribution spec (TOML) for held-out distributions.
    #[arg(long)]
    scenes: Option<PathBuf>,
    #[arg(long, default_value_t = 90.0)]
    timeout_s: f64,
    #[arg(long, default_value = "out/eval")]
    out: PathBuf,
}

fn eval(args: EvalArgs) -> Result<()> {
    let tasks = if args.tasks == "all" {
        TaskFamily::ALL.to_vec()
    } else {
        args.tasks
            .split(',')
            .map(|t| t.trim().parse::<TaskFamily>())
            .collect::<Result<Vec<_>, _>>()?
    };
    let methods = if args.methods == "all" {
        vec![Method::OpenLoop, Method::SvmNoInpaint, Method::Svm]
    } else {
        args.methods
            .split(',')
            .map(|m| m.trim().parse::<Method>().map_err(|e| anyhow::anyhow!(e)))
            .collect::<Result<Vec<_>>>()?
    };
    if args.episodes == 0 {
        bail!("--episodes must be at least 1");
    }
    let (config, _) = pipeline_config(args.config)?;
    if let Some(p) = &args.scenes {
        SceneSpec::load(p)?;
    }
    let opts = svm::eval::EvalOptions {
        config,
        scenes: args.scenes,
        tasks,
        methods,
        episodes: args.episodes,
        seed: args.seed,
        out: args.out.clone(),
        timeout_s: args.timeout_s,
    };
    let report = svm::eval::run(&opts)?;
    svm::eval::write(&report, &args.out)?;
    print!("{}", svm::eval::markdown(&report));
    println!(
        "wrote {} and {}",
        args.out.join("table.md").display(),
        args.out.join("results.json").display()
    );
    Ok(())
}

fn load_spec(path: Option<&Path>) -> Result<SceneSpec> {
    Ok(match path {
        Some(p) => SceneSpec::load(p)?,
        None => SceneSpec::default_spec()?,
    })
}

fn load_robot() -> Result<(Arc<StretchKinematics>, Arc<GripperModel>)> {
    let kinematics = Arc::new(StretchKinematics::load_default()?);
    let gripper = Arc::new(GripperModel::load(&kinematics)?);
    Ok((kinematics, gripper))
}

/// Parses `--joints`: inline JSON if it starts with `{`, else a JSON file.
fn parse_joints(arg: &str) -> Result<BTreeMap<String, f64>> {
    let text = if arg.trim_start().starts_with('{') {
        arg.to_string()
    } else {
        std::fs::read_to_string(arg).with_context(|| format!("cannot read joints file {arg}"))?
    };
    serde_json::from_str(&text).with_context(|| {
        format!("--joints must be a JSON object of joint names to numbers, got {text}")
    })
}

fn families(task: &str) -> Result<Vec<TaskFamily>> {
    if task == "all" {
        return Ok(TaskFamily::ALL.to_vec());
    }
    Ok(vec![task.parse::<TaskFamily>()?])
}

fn sim_render(
    task: &str,
    seed: u64,
    joints: Option<&str>,
    scenes: Option<&Path>,
    out: &Path,
) -> Result<()> {
    let families = families(task)?;
    let spec = load_spec(scenes)?;
    let joint_values = joints.map(parse_joints).transpose()?;
    let (kinematics, gripper) = load_robot()?;
    let mut tiles = Vec::new();
    for family in &families {
        let mut world = World::new(&spec, *family, seed, kinematics.clone(), gripper.clone())?;
        if let Some(values) = &joint_values {
            let joints = kinematics.joints_from_names(values, world.scene.start)?;
            world.set_joints(joints)?;
        }
        let mut frame = Frame::new(
            spec.camera.width,
            spec.camera.height,
            spec.camera.depth_scale_m,
        );
        world.render(&mut frame);
        let dir = if families.len() == 1 {
            out.to_path_buf()
        } else {
            out.join(family.name())
        };
        let meta = export::write_render(&world, &frame, &dir)?;
        tiles.push(export::preview_tile(&frame, meta.target_pixel));
        let pixel = meta
            .target_pixel
            .map(|[u, v]| format!("({u:.1}, {v:.1})"))
            .unwrap_or_else(|| "off-image".into());
        println!(
            "{}: {} | target pixel {pixel} | gripper {:.1} % of the image | wrote {}",
            world.scene.id,
            meta.description,
            100.0 * meta.gripper_fraction,
            dir.display()
        );
    }
    if families.len() > 1 {
        let path = out.join("overview.png");
        export::save_rgb(&export::overview(&tiles), &path)?;
        println!("overview: {}", path.display());
    }
    Ok(())
}

fn bench_detector(
    detector: &Path,
    tasks: &str,
    seeds: std::ops::Range<u64>,
    views: usize,
    scenes: Option<&Path>,
    out: Option<&Path>,
) -> Result<()> {
    let tasks = tasks
        .split(',')
        .map(|t| t.trim().parse::<TaskFamily>())
        .collect::<Result<Vec<_>, _>>()?;
    let result = svm::bench_detector::run(&svm::bench_detector::DetectorBenchOptions {
        detector,
        tasks,
        seeds,
        views,
        scenes,
        pictures: out,
    })?;
    print!("{}", svm::bench_detector::markdown(&result));
    if let Some(dir) = out {
        std::fs::create_dir_all(dir).with_context(|| format!("create {}", dir.display()))?;
        let path = dir.join("detector.json");
        std::fs::write(&path, serde_json::to_string_pretty(&result)?)
            .with_context(|| format!("write {}", path.display()))?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn sim_dataset(
    images: usize,
    seed: u64,
    classes: &str,
    scenes: Option<&Path>,
    out: &Path,
) -> Result<()> {
    let classes: Vec<String> = classes
        .split(',')
        .map(|c| c.trim().to_string())
        .filter(|c| !c.is_empty())
        .collect();
    if classes.is_empty() || images == 0 {
        bail!("--classes needs at least one label and --n at least one image");
    }
    let spec = load_spec(scenes)?;
    let (kinematics, gripper) = load_robot()?;
    let opts = svm_sim::dataset::DatasetOptions {
        images,
        seed,
        classes,
        ..Default::default()
    };
    let started = std::time::Instant::now();
    let index = svm_sim::dataset::write_dataset(&spec, kinematics, gripper, &opts, out, |done| {
        if done % 200 == 0 || done == images {
            eprintln!(
                "{done}/{images} images ({:.0} s)",
                started.elapsed().as_secs_f64()
            );
        }
    })?;
    let mut per_class = vec![0usize; opts.classes.len()];
    for b in index.iter().flat_map(|i| &i.boxes) {
        per_class[b.class] += 1;
    }
    let empty = index.iter().filter(|i| i.boxes.is_empty()).count();
    let counts: Vec<String> = opts
        .classes
        .iter()
        .zip(&per_class)
        .map(|(c, n)| format!("{c} {n}"))
        .collect();
    println!(
        "wrote {images} images to {} | boxes: {} | images without a box: {empty}",
        out.display(),
        counts.join(", ")
    );
    Ok(())
}

fn sim_fk(joints: &str, frame: &str) -> Result<()> {
    let kinematics = StretchKinematics::load_default()?;
    let values = parse_joints(joints)?;
    let positions = kinematics.urdf_positions_from_names(&values)?;
    let model = kinematics.model();
    let Some(link) = model.link_id(frame) else {
        let mut names: Vec<&str> = model.links.iter().map(|l| l.name.as_str()).collect();
        names.sort_unstable();
        bail!(
            "unknown link `{frame}`; links of the URDF: {}",
            names.join(", ")
        );
    };
    let mut poses = Vec::new();
    model.forward_kinematics(&positions, &[], &mut poses);
    let out = serde_json::json!({
        "frame": frame,
        "base_from_frame": export::matrix_rows(&poses[link.0]),
    });
    println!("{out}");
    Ok(())
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

fn bench_pipeline(
    seconds: f64,
    task: &str,
    seed: u64,
    config: Option<PathBuf>,
    out: Option<&Path>,
) -> Result<()> {
    let family: TaskFamily = task.parse()?;
    if !seconds.is_finite() || seconds <= 0.0 {
        bail!("--seconds must be positive");
    }
    let (config, _) = pipeline_config(config)?;
    let pictures = std::env::temp_dir().join(format!("svm-bench-pipeline-{}", std::process::id()));
    let mut aggregate = svm::bench_pipeline::PipelineAggregate::default();
    let mut next_seed = seed;
    while aggregate.seconds() < seconds {
        let options = EpisodeOptions {
            config: config.clone(),
            scenes: None,
            task: family,
            seed: next_seed,
            method: Method::Svm,
            out: pictures.clone(),
            timeout_s: 90.0,
            log_stages: StageLogs::Quiet,
            faults: Vec::new(),
            record: None,
            telemetry: true,
        };
        let result = run_episode(&options)?;
        eprintln!(
            "seed {next_seed}: {} in {:.1} s ({:.0} of {seconds:.0} s measured)",
            if result.success { "success" } else { "failure" },
            result.duration_s,
            aggregate.seconds() + result.telemetry.as_ref().map_or(0.0, |t| t.window_s)
        );
        if let Some(t) = &result.telemetry {
            aggregate.add(t);
        }
        next_seed += 1;
    }
    let _ = std::fs::remove_dir_all(&pictures);
    let report = aggregate.report(family.name());
    println!("{}", svm::bench_pipeline::markdown(&report));
    if let Some(dir) = out {
        let json = svm::bench_pipeline::write_json(dir, &report)?;
        let plots = aggregate.plots(dir)?;
        println!(
            "wrote {} and {}",
            json.display(),
            plots
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
    Ok(())
}

fn bench_swap(task: &str, seed: u64, config: Option<PathBuf>, out: Option<&Path>) -> Result<()> {
    let family: TaskFamily = task.parse()?;
    if family.semantic() {
        bail!("svm bench swap needs a clicked-target task (the perception swap goes to tracker:klt); `{task}` is semantic");
    }
    let (config, _) = pipeline_config(config)?;
    let rows = svm::bench_swap::run(&config, family, seed)?;
    println!("{}", svm::bench_swap::markdown(&rows, family.name(), seed));
    if let Some(dir) = out {
        let path = svm::bench_swap::write_json(dir, &rows)?;
        println!("wrote {}", path.display());
    }
    Ok(())
}

fn bench_transport(quick: bool, out: Option<&Path>) -> Result<()> {
    let me = std::env::current_exe().context("locating the svm binary")?;
    let bench = svm::bench_transport::TransportBench::new(quick, me);
    eprintln!(
        "svm bench transport: {} and {} messages per size (small, large) per transport…",
        bench.messages_small, bench.messages_large
    );
    let results = bench.run()?;
    println!("{}", svm::bench_transport::markdown(&results));
    let frame = results
        .iter()
        .filter(|r| r.payload.starts_with("RgbdFrame"))
        .map(|r| format!("{} {:.1}×", r.transport, r.p50_ratio_to_iceoryx2))
        .collect::<Vec<_>>()
        .join(", ");
    println!("p50 relative to iceoryx2 for a 640x480 RgbdFrame: {frame}");
    if let Some(dir) = out {
        let json = svm::bench_transport::write_json(dir, &results)?;
        let png = svm::plots::transport(dir, &results)?;
        println!("wrote {} and {}", json.display(), png.display());
    }
    Ok(())
}

fn bench_render(frames: usize, seed: u64, out: Option<&Path>) -> Result<()> {
    if frames == 0 {
        bail!("--frames must be at least 1");
    }
    let spec = SceneSpec::default_spec()?;
    let (kinematics, gripper) = load_robot()?;
    let budget_ms = 1000.0 / 30.0;
    println!(
        "wrist camera render, {}x{}, {} rayon threads, {frames} frames per family",
        spec.camera.width,
        spec.camera.height,
        rayon::current_num_threads()
    );
    println!("| family | p50 ms | p99 ms | max ms | mean ms | p50 / 33.3 ms budget |");
    println!("|---|---|---|---|---|---|");
    let mut rows = Vec::new();
    let mut all = Vec::new();
    for family in TaskFamily::ALL {
        let mut world = World::new(&spec, family, seed, kinematics.clone(), gripper.clone())?;
        let mut frame = Frame::new(
            spec.camera.width,
            spec.camera.height,
            spec.camera.depth_scale_m,
        );
        world.render(&mut frame); // warm-up: buffers and tables
        let mut times = Vec::with_capacity(frames);
        for _ in 0..frames {
            let t0 = Instant::now();
            world.render(&mut frame);
            times.push(t0.elapsed().as_secs_f64() * 1e3);
        }
        let mean = times.iter().sum::<f64>() / times.len() as f64;
        all.extend_from_slice(&times);
        times.sort_by(|a, b| a.total_cmp(b));
        let (p50, p99, max) = (
            percentile(&times, 0.5),
            percentile(&times, 0.99),
            percentile(&times, 1.0),
        );
        println!(
            "| {family} | {p50:.2} | {p99:.2} | {max:.2} | {mean:.2} | {:.2} |",
            p50 / budget_ms
        );
        rows.push(serde_json::json!({
            "family": family.name(), "frames": frames,
            "p50_ms": p50, "p99_ms": p99, "max_ms": max, "mean_ms": mean,
        }));
    }
    all.sort_by(|a, b| a.total_cmp(b));
    let p50 = percentile(&all, 0.5);
    println!(
        "all families: p50 {p50:.2} ms, p99 {:.2} ms = {:.1}x faster than the 33.3 ms frame budget at p50",
        percentile(&all, 0.99),
        budget_ms / p50
    );
    if let Some(dir) = out {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let path = dir.join("render.json");
        std::fs::write(&path, serde_json::to_string_pretty(&rows)?)
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}
