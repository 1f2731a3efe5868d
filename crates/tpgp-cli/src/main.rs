//! The `tpgp` command line tool: train TPGP skills from MCAP demonstration logs, roll them
//! out, evaluate them, inspect logs and generate synthetic sets.
//!
//! Exit codes: 0 success, 1 runtime error (bad file, failed training, ...), 2 usage error.

mod bench;
mod bench_active;
mod bench_incremental;
mod bench_paper;
mod bench_step;
mod eval;
mod frame_spec;
mod inspect;
mod output;
mod plot;
mod progress;
mod rollout;
mod suggest;
mod synth;
mod train;

// `tpgp bench` reports allocations per call.
#[global_allocator]
static GLOBAL: tpgp_core::testing::CountingAlloc = tpgp_core::testing::CountingAlloc;

use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use tpgp_core::mcap::{ReadLimits, ReadOptions};

/// An error in how the command was called (exit code 2), found after argument parsing.
#[derive(Debug)]
pub struct UsageError(pub String);

impl std::fmt::Display for UsageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UsageError {}

/// Return a usage error (exit code 2) from the current function.
#[macro_export]
macro_rules! usage {
    ($($arg:tt)*) => {
        return Err(anyhow::Error::new($crate::UsageError(format!($($arg)*))))
    };
}

#[derive(Debug, Parser)]
#[command(
    name = "tpgp",
    version,
    about = "Task-Parameterised Gaussian Processes: learn multi-frame skills from MCAP demonstrations"
)]
struct Cli {
    /// No progress bars (they are also off when stderr is not a terminal).
    #[arg(short, long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

/// Where demonstrations come from and how to read them.
#[derive(Debug, Clone, Args)]
pub struct ReadArgs {
    /// Trajectory topic (needed when a file has several pose topics: PoseStamped, PoseInFrame,
    /// or else Odometry, PoseWithCovarianceStamped, TransformStamped).
    #[arg(long, value_name = "TOPIC")]
    pub pose_topic: Option<String>,
    /// Most trajectory samples in one demonstration (a guard against huge or malicious logs).
    #[arg(long, value_name = "N", default_value_t = ReadLimits::DEFAULT_MAX_SAMPLES)]
    pub max_samples: usize,
    /// Most trajectory, transform and gripper messages decoded from one recording.
    #[arg(long, value_name = "N", default_value_t = ReadLimits::DEFAULT_MAX_MESSAGES)]
    pub max_messages: usize,
    /// Largest MCAP record (message, schema, ...) in bytes.
    #[arg(long, value_name = "BYTES", default_value_t = ReadLimits::DEFAULT_MAX_RECORD_BYTES)]
    pub max_record_bytes: usize,
    /// Most values (fields, array elements, transforms) one message may decode to.
    #[arg(long, value_name = "N", default_value_t = ReadLimits::DEFAULT_MAX_MESSAGE_ENTRIES)]
    pub max_message_entries: usize,
    /// Most samples, transforms and gripper values kept from one recording.
    #[arg(long, value_name = "N", default_value_t = ReadLimits::DEFAULT_MAX_ENTRIES)]
    pub max_entries: usize,
    /// Most bytes read from one recording once its chunks are unpacked.
    #[arg(long, value_name = "BYTES", default_value_t = ReadLimits::DEFAULT_MAX_DECODED_BYTES)]
    pub max_decoded_bytes: u64,
    /// Do not check MCAP chunk and data-section CRCs.
    #[arg(long)]
    pub no_crc_check: bool,
    /// Gripper topic: std_msgs/Float64, Float32 or Bool, or sensor_msgs/JointState with
    /// --gripper-joint (default: /gripper when present).
    #[arg(long, value_name = "TOPIC")]
    pub gripper_topic: Option<String>,
    /// The joint of a JointState gripper topic whose position is the gripper value.
    #[arg(long, value_name = "NAME")]
    pub gripper_joint: Option<String>,
    /// Take the trajectory from this TF frame (e.g. the end effector published by
    /// robot_state_publisher) instead of a pose topic, in the root frame of its TF tree.
    #[arg(long, value_name = "FRAME", conflicts_with = "pose_topic")]
    pub pose_frame: Option<String>,
}

impl ReadArgs {
    /// The caps these arguments set.
    pub fn limits(&self) -> ReadLimits {
        ReadLimits {
            max_samples: self.max_samples,
            max_messages: self.max_messages,
            max_record_bytes: self.max_record_bytes,
            max_message_entries: self.max_message_entries,
            max_entries: self.max_entries,
            max_decoded_bytes: self.max_decoded_bytes,
            check_crcs: !self.no_crc_check,
        }
    }

    /// Reading options with these arguments and the given frames and dimension.
    pub fn options(&self, frames: Option<Vec<String>>, dim: Option<usize>) -> ReadOptions {
        ReadOptions {
            pose_topic: self.pose_topic.clone(),
            frames,
            dim,
            gripper_topic: self.gripper_topic.clone(),
            gripper_joint: self.gripper_joint.clone(),
            pose_frame: self.pose_frame.clone(),
            limits: self.limits(),
        }
    }
}

/// Say on stderr what reading a recording decided or noticed (dropped samples, moving frames,
/// frames left out, time gaps), once per note.
pub fn print_notes(recording: &tpgp_core::mcap::Recording) {
    for n in &recording.notes {
        eprintln!("note: {}: {n}", recording.source.display());
    }
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Train a model from demonstrations (.mcap files, rosbag2 directories or folders of them).
    Train(train::TrainArgs),
    /// Roll a model out for given frames and start; write CSV, JSON or MCAP.
    Rollout(rollout::RolloutArgs),
    /// Roll out for each recording's frames and start, and compare with the recording.
    Eval(eval::EvalArgs),
    /// List topics, schemas, message counts and duration, and what tpgp would read.
    Inspect(inspect::InspectArgs),
    /// Suggest frame configurations to demonstrate next: where the model is least reliable.
    Suggest(suggest::SuggestArgs),
    /// Write a synthetic task's train/ and test/ sets as ROS 2 MCAP files.
    Synth(synth::SynthArgs),
    /// Draw demonstrations, rollouts, relevance or alignment as PNG or SVG.
    Plot(plot::PlotArgs),
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        which: bench::BenchCommand,
    },
}

fn run(cli: Cli) -> anyhow::Result<()> {
    let quiet = cli.quiet;
    match cli.command {
        Command::Train(a) => train::run(&a, quiet),
        Command::Rollout(a) => rollout::run(&a),
        Command::Eval(a) => eval::run(&a, quiet),
        Command::Inspect(a) => inspect::run(&a),
        Command::Suggest(a) => suggest::run(&a),
        Command::Synth(a) => synth::run(&a, quiet),
        Command::Plot(a) => plot::run(&a),
        Command::Bench { which } => bench::run(&which),
    }
}

/// Die quietly, as other Unix tools do, when whoever reads our output goes away
/// (`tpgp eval ... | head -1`). Rust ignores SIGPIPE, so every `println!` to a closed pipe
/// would panic instead (exit 101).
#[cfg(unix)]
#[allow(unsafe_code)]
fn default_sigpipe() {
    // SAFETY: called first thing in main, before any other thread exists; SIG_DFL is a valid
    // disposition for SIGPIPE and no handler of ours is replaced.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

#[cfg(not(unix))]
fn default_sigpipe() {}

/// What clap's `Error::exit` does (help and version to stdout with exit 0, usage errors to
/// stderr with exit 2), with over-long words of a usage error shortened as in every other
/// error message.
fn clap_exit(e: &clap::Error) -> ExitCode {
    let text = e.render().to_string();
    if e.use_stderr() {
        eprint!("{}", tpgp_core::shorten_words(&text, tpgp_core::MAX_WORD));
    } else {
        print!("{text}");
    }
    ExitCode::from(u8::try_from(e.exit_code()).unwrap_or(2))
}

fn main() -> ExitCode {
    default_sigpipe();
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => return clap_exit(&e),
    };
    match run(cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", tpgp_core::error_message(e.as_ref()));
            if e.downcast_ref::<UsageError>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}
