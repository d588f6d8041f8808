//! The command line of `svm`.

use std::path::PathBuf;

use clap::{Parser, Subcommand};

/// `svm`: operate, evaluate and look at the SVM pipeline.
#[derive(Parser)]
#[command(
    name = "svm",
    version,
    about = "Servoing with Vision Models on a Stretch RE2"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand)]
pub enum Command {
    /// Start every stage of a pipeline config as child processes; Ctrl-C or `svm down` stops them.
    Up {
        /// Pipeline config (TOML); default: the world's (config/sim.toml, config/mujoco.toml).
        #[arg(long)]
        config: Option<PathBuf>,
        /// The simulated world: `rust` (the project's own) or `mujoco`.
        #[arg(long, value_enum)]
        world: Option<svm_supervisor::World>,
        /// Scene of the simulated robot (a real robot's config ignores it).
        #[arg(long, default_value = "light-button")]
        task: String,
        /// Seed of the scene (simulated robot only).
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Stream every stage's output to a running Rerun viewer (`rerun` from .venv) at this
        /// gRPC URL, through the viewer stage.
        #[arg(long, value_name = "URL", num_args = 0..=1,
              default_missing_value = "rerun+http://127.0.0.1:9876/proxy")]
        rerun: Option<String>,
    },
    /// Stop a pipeline started by `svm up` (asks its supervisor over iceoryx2).
    Down {
        /// Pipeline config (TOML); default: config/sim.toml.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Per stage: name, backend, pid, state, restarts, the supervisor's last event, message
    /// rate and processing time.
    Status {
        /// Pipeline config (TOML); default: config/sim.toml.
        #[arg(long)]
        config: Option<PathBuf>,
        /// One JSON list instead of the table.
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
        /// Pipeline config (TOML); default: config/sim.toml.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Save the newest wrist-camera frame of a running pipeline as a PNG, to pick a click on.
    Frame {
        /// Pipeline config (TOML); default: config/sim.toml.
        #[arg(long)]
        config: Option<PathBuf>,
        /// The picture.
        #[arg(long, default_value = "out/wrist.png")]
        out: PathBuf,
        /// The frame as the inpainter painted it, gripper removed.
        #[arg(long)]
        inpainted: bool,
    },
    /// Give a running pipeline a goal by hand — a click on the newest wrist frame or a label —
    /// and follow it until done or failed; Ctrl-C cancels it.
    Goal {
        /// Pipeline config (TOML); default: config/sim.toml.
        #[arg(long)]
        config: Option<PathBuf>,
        /// The target's pixel, column and row, on the newest frame (see `svm frame`).
        #[arg(long, value_name = "U,V", value_parser = crate::live::parse_click)]
        click: Option<[f64; 2]>,
        /// A label for the detector instead (`knob`, `handle`).
        #[arg(long, conflicts_with = "click")]
        label: Option<String>,
        /// push (buttons, switches, books) or grasp (knobs, handles).
        #[arg(long, value_enum, default_value_t = GoalInteraction::Push)]
        interaction: GoalInteraction,
        /// svm, svm-no-inpaint, open-loop, svm+tool or svm+tool+click.
        #[arg(long, default_value = "svm+tool+click")]
        method: svm_eval::Method,
        /// Give up (and cancel the goal) after this long (s).
        #[arg(long, default_value_t = 120.0)]
        timeout_s: f64,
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
        /// Where the episode's picture goes.
        #[arg(long, default_value = "out/run")]
        out: PathBuf,
    },
    /// Tasks × methods × N seeded episodes through the real pipeline: the paper's Table I in
    /// table.md and on stdout (Wilson intervals, median errors, failures by cause),
    /// results.json (one entry per episode), a picture of every failed episode in pictures/.
    /// `svm eval budget` is the error budget.
    Eval(EvalCommand),
    /// Look at the simulated world.
    #[command(subcommand)]
    Sim(SimCommand),
    /// Benchmarks that print numbers and ratios (`svm bench --help`; run by `svm-bench`).
    #[command(disable_help_flag = true)]
    Bench {
        /// The benchmark and its options, handed to `svm-bench`.
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        args: Vec<String>,
    },
}

/// What `svm goal` does at the target.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum GoalInteraction {
    /// Push it along its surface's normal with the push tool.
    Push,
    /// Close the fingers around it.
    Grasp,
}

/// What one episode runs (`svm run`, `svm record`).
#[derive(clap::Args)]
pub struct EpisodeArgs {
    /// Pipeline config (TOML); default: the world's (config/sim.toml, config/mujoco.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The simulated world: `rust` (the project's own, the default) or `mujoco`.
    #[arg(long, value_enum)]
    pub world: Option<svm_supervisor::World>,
    /// Task family.
    #[arg(long)]
    pub task: String,
    /// Scene seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// svm, svm-no-inpaint, open-loop, svm+tool or svm+tool+click.
    #[arg(long, default_value = "svm")]
    pub method: String,
    /// Scene-distribution spec (TOML).
    #[arg(long)]
    pub scenes: Option<PathBuf>,
    /// The episode's time limit (s).
    #[arg(long, default_value_t = 90.0)]
    pub timeout_s: f64,
    /// Forward the stages' and the supervisor's logs to stderr.
    #[arg(long)]
    pub verbose: bool,
    /// Inject a fault during the servo phase (repeatable): kill:STAGE@SECONDS (SIGKILL),
    /// hang:STAGE@SECONDS (SIGSTOP) or swap:STAGE=BACKEND[,key=value…]@SECONDS, seconds after
    /// the servo phase began. The result's `faults` and `safety` say what followed.
    #[arg(long = "fault", value_name = "FAULT")]
    pub faults: Vec<svm_eval::Fault>,
    /// Run a stage on another backend than the config says (repeatable):
    /// STAGE=BACKEND[,key=value…], e.g. inpainter=reproject+onnx or
    /// perception=tracker:klt,points=30 (the settings as `svm swap --set` takes them).
    #[arg(long = "backend", value_name = "STAGE=BACKEND")]
    pub backends: Vec<svm_supervisor::BackendChoice>,
    /// Log the episode to this Rerun recording (.rrd) through the viewer stage (`rerun FILE`
    /// opens it; docs/operating.md#watching-an-episode).
    #[arg(long, value_name = "FILE.rrd")]
    pub rerun: Option<PathBuf>,
    #[command(flatten)]
    pub imperfections: ImperfectionArgs,
}

/// Imperfections switched off for diagnosis (`svm run`, `svm eval`).
#[derive(clap::Args, Clone)]
pub struct ImperfectionArgs {
    /// `none`: every imperfection of the scene file off (an ideal robot and depth sensor).
    #[arg(long = "imperfections", value_name = "all|none", default_value = "all")]
    pub base: String,
    /// KEY=VALUE: one key of the scene file's `[imperfections]` (repeatable; after
    /// --imperfections), e.g. camera_translation_m=0.
    #[arg(long = "imperfection", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

impl ImperfectionArgs {
    /// The overrides, checked.
    pub fn overrides(&self) -> anyhow::Result<svm_sim::ImperfectionOverrides> {
        Ok(svm_sim::ImperfectionOverrides::parse(
            &self.base, &self.set,
        )?)
    }
}

/// `svm eval` and its `budget`.
#[derive(clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct EvalCommand {
    #[command(subcommand)]
    pub sub: Option<EvalSub>,
    #[command(flatten)]
    pub table: EvalArgs,
}

/// `svm eval …` subcommands.
#[derive(Subcommand)]
pub enum EvalSub {
    /// The error budget: one method (open loop by default) with every imperfection, with
    /// none, and with each alone; prints success rate and median final error per row and
    /// writes budget.md, budget.json and each row's evaluation under --out.
    Budget(BudgetArgs),
}

/// What `svm eval budget` runs.
#[derive(clap::Args)]
pub struct BudgetArgs {
    /// Pipeline config (TOML); default: the world's (config/sim.toml, config/mujoco.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The simulated world: `rust` (the project's own, the default) or `mujoco`.
    #[arg(long, value_enum)]
    pub world: Option<svm_supervisor::World>,
    /// Comma-separated families, or `all`.
    #[arg(long, default_value = "all")]
    pub tasks: String,
    /// The method measured.
    #[arg(long, default_value = "open-loop")]
    pub method: String,
    /// Episodes per task and row.
    #[arg(long, default_value_t = 3)]
    pub episodes: u64,
    /// Episode i of every cell uses seed S + i.
    #[arg(long, default_value_t = 100)]
    pub seed: u64,
    /// Scene-distribution spec (TOML) whose imperfections are budgeted.
    #[arg(long)]
    pub scenes: Option<PathBuf>,
    /// Comma-separated imperfection keys that get a row alone (default: every one not zero).
    #[arg(long)]
    pub only: Option<String>,
    /// Each episode's time limit (s).
    #[arg(long, default_value_t = 90.0)]
    pub timeout_s: f64,
    /// Where budget.md, budget.json and rows/ go.
    #[arg(long, default_value = "out/budget")]
    pub out: PathBuf,
    /// Pipelines run side by side, each in its own iceoryx2 domain and service prefix, the
    /// episodes split between them (the same episodes whatever N is); each needs about one
    /// core (see the report's cores per pipeline).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=64))]
    pub jobs: u16,
}

/// What `svm eval` runs.
#[derive(clap::Args)]
pub struct EvalArgs {
    /// Pipeline config (TOML); default: the world's (config/sim.toml, config/mujoco.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The simulated world: `rust` (the project's own, the default) or `mujoco`.
    #[arg(long, value_enum)]
    pub world: Option<svm_supervisor::World>,
    /// Comma-separated families, or `all`.
    #[arg(long, default_value = "all")]
    pub tasks: String,
    /// Comma-separated methods (svm, svm-no-inpaint, open-loop, svm+tool, svm+tool+click), or
    /// `all`.
    #[arg(long, default_value = "all")]
    pub methods: String,
    /// Episodes per task and method.
    #[arg(long, default_value_t = 10)]
    pub episodes: u64,
    /// Episode i of every cell uses seed S + i.
    #[arg(long, default_value_t = 100)]
    pub seed: u64,
    /// Scene-distribution spec (TOML) for held-out distributions.
    #[arg(long)]
    pub scenes: Option<PathBuf>,
    /// Each episode's time limit (s).
    #[arg(long, default_value_t = 90.0)]
    pub timeout_s: f64,
    /// Where table.md, results.json and pictures/ go.
    #[arg(long, default_value = "out/eval")]
    pub out: PathBuf,
    /// Pipelines run side by side, each in its own iceoryx2 domain and service prefix, the
    /// episodes split between them (the same episodes whatever N is); each needs about one
    /// core (see the report's cores per pipeline).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=64))]
    pub jobs: u16,
    /// Run a stage on another backend than the config says (repeatable):
    /// STAGE=BACKEND[,key=value…], e.g. inpainter=reproject+onnx.
    #[arg(long = "backend", value_name = "STAGE=BACKEND")]
    pub backends: Vec<svm_supervisor::BackendChoice>,
    #[command(flatten)]
    pub imperfections: ImperfectionArgs,
}

#[derive(Subcommand)]
pub enum SimCommand {
    /// Render the wrist camera of a scene: rgb.png, depth.png (16-bit), mask.png, meta.json.
    Render {
        /// Task family (knob-cabinet, knob-drawer, handle-cabinet, light-button, book-push,
        /// toggle-switch) or `all` for one sub-folder per family plus overview.png.
        #[arg(long)]
        task: String,
        /// Scene seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// The world that renders: `rust` (the project's renderer) or `mujoco` (MuJoCo's, the
        /// start view only, through .venv's svm-render-mujoco).
        #[arg(long, value_enum, default_value_t = svm_supervisor::World::Rust)]
        world: svm_supervisor::World,
        /// Joint values as JSON (inline, or a file path): URDF joint names, `wrist_extension`,
        /// `base_x`, `base_y`, `base_theta`. Joints not given keep the family's start pose.
        #[arg(long)]
        joints: Option<String>,
        /// Scene-distribution spec (TOML); default: the shipped config/scenes/default.toml.
        #[arg(long)]
        scenes: Option<PathBuf>,
        /// The output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Labelled detector training images of all six families from varied viewpoints, rendered
    /// without the robot: images/*.png, labels/*.txt (YOLO), classes.txt, index.json.
    Dataset {
        /// Number of images (the families take turns).
        #[arg(long, default_value_t = 2000)]
        n: usize,
        /// First scene seed; the defaults (1000000 in the Rust world, 4000000 in MuJoCo) keep
        /// training scenes apart from evaluation seeds and the two worlds' scenes apart.
        #[arg(long)]
        seed: Option<u64>,
        /// The world that renders: `rust` (the project's renderer) or `mujoco` (MuJoCo's,
        /// through .venv's svm-dataset-mujoco; same layout).
        #[arg(long, value_enum, default_value_t = svm_supervisor::World::Rust)]
        world: svm_supervisor::World,
        /// Labels to box, comma-separated, in class-id order.
        #[arg(long, default_value = "knob,handle")]
        classes: String,
        /// Scene-distribution spec (TOML).
        #[arg(long)]
        scenes: Option<PathBuf>,
        /// The output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Inpainter training crops, cut as `inpainter:onnx` cuts them: per crop the raw frame
    /// (holes black), the gripper mask (255 = known) and the gripper-free render of the same
    /// true camera, `size`×`size` PNGs, and index.json.
    InpaintDataset {
        /// Number of views (the families take turns; one or two crops each).
        #[arg(long, default_value_t = 2000)]
        n: usize,
        /// First scene seed; the default keeps training scenes apart from evaluation seeds.
        #[arg(long, default_value_t = 2_000_000)]
        seed: u64,
        /// Crop side after resizing (the inpainter file's `input_size`).
        #[arg(long, default_value_t = 256)]
        size: usize,
        /// Context around each hole region (the inpainter file's `crop_margin_px`).
        #[arg(long, default_value_t = 24)]
        margin: usize,
        /// Scene-distribution spec (TOML).
        #[arg(long)]
        scenes: Option<PathBuf>,
        /// The output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// Point-tracking sequences for a learned tracker: scripted approaches (a jittered start,
    /// a random stand-off and frame spacing), each view painted by `reproject` as the stage
    /// paints it and resized to the model's input, with the true track and visibility of
    /// points on the scene (the target first) from the true camera.
    TrackDataset {
        /// Number of sequences (the families take turns).
        #[arg(long, default_value_t = 600)]
        n: usize,
        /// Views per sequence.
        #[arg(long, default_value_t = 10)]
        views: usize,
        /// Points per sequence.
        #[arg(long, default_value_t = 32)]
        points: usize,
        /// Model input `HEIGHT,WIDTH` (the tracker file's input size).
        #[arg(long, default_value = "120,160")]
        size: String,
        /// First scene seed; the default keeps training scenes apart from evaluation seeds.
        #[arg(long, default_value_t = 3_000_000)]
        seed: u64,
        /// Scene-distribution spec (TOML).
        #[arg(long)]
        scenes: Option<PathBuf>,
        /// The output folder.
        #[arg(long)]
        out: PathBuf,
    },
    /// One episode's scene as JSON on stdout: the solids with their poses, materials, the
    /// target and its articulation with this episode's physics, the start pose and the
    /// imperfections drawn for the seed (what the MuJoCo world builds its scene from).
    Scene {
        /// Task family.
        #[arg(long)]
        task: String,
        /// Scene seed.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Scene-distribution spec (TOML); default: the shipped config/scenes/default.toml.
        #[arg(long)]
        scenes: Option<PathBuf>,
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
