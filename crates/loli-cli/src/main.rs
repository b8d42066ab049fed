//! `loli`: identify dampers from rig data and pack them as FMUs. It parses the command line,
//! runs one subcommand of the library and maps its error to the exit code.

use clap::{Parser, Subcommand};
use loli_cli::commands::{self, BenchArgs, EvalArgs, LoopArgs, PackArgs, RigArgs, StudyArgs, SweepArgs, TrainArgs};

#[derive(Parser)]
#[command(name = "loli", version, about = "LOLIMOT damper identification from rig data, packed as FMI 2.0 and 3.0 FMUs")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Generate "measured" damper data with the physics-based rig simulator
    Rig(RigArgs),
    /// Train a LOLI damper model by LOLIMOT
    Train(TrainArgs),
    /// Error against the number of local models for F(v), F(l,v), F(v,a), F(l,v,a) (the seed's Fig. 5)
    Study(StudyArgs),
    /// Closed identification loop: residual → missing effect → added → error before and after
    Loop(LoopArgs),
    /// Pack damper.fmu and quarter_car.fmu
    Pack(PackArgs),
    /// Benchmarks: LOLIMOT training time against N, quarter-car steps per second
    Bench(BenchArgs),
    /// Apply a parameter file to a record: NRMSE, predicted force, plots
    Eval(EvalArgs),
    /// Damper files × roads × speeds × vehicles through quarter_car.fmu on Dask: ride metrics, conflict diagram
    Sweep(SweepArgs),
}

fn main() {
    let result = match Cli::parse().cmd {
        Cmd::Rig(a) => commands::rig(a),
        Cmd::Train(a) => commands::train(a),
        Cmd::Study(a) => commands::study(a),
        Cmd::Loop(a) => commands::run_loop(a),
        Cmd::Pack(a) => commands::pack(a),
        Cmd::Bench(a) => commands::bench(a),
        Cmd::Eval(a) => commands::eval(a),
        Cmd::Sweep(a) => commands::sweep(a),
    };
    if let Err(e) = result {
        eprintln!("loli: error: {e:#}");
        std::process::exit(1);
    }
}
