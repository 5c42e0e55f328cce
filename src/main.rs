//! `impactobs`: command-line front end over impactobs-core. Each
//! subcommand lives in its own module; contracts are in DESIGN.md.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod cmd_compare;
mod cmd_design;
mod cmd_fmu;
mod cmd_identify;
mod cmd_lcp;
mod cmd_simulate;
mod csv_pipeline;
mod output;

#[derive(Parser)]
#[command(name = "impactobs", version, about = "State observers for mechanical systems with impacts")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a model with the Paoli–Schatzman or Moreau scheme and write a CSV.
    Simulate(cmd_simulate::Args),
    /// Solve one LCP given in the Siconos test-set format.
    Lcp(cmd_lcp::Args),
    /// Check observability and design passivity-type observer gains (LMI).
    Design(cmd_design::Args),
    /// Run the virtual chapter-7 experiment and compare the observers.
    Compare(cmd_compare::Args),
    /// Write the observer and plant FMUs for a model.
    Fmu(cmd_fmu::Args),
    /// Identify a model's parameters from recorded runs (§7.2).
    Identify(cmd_identify::Args),
}

fn main() -> ExitCode {
    // Before anything else: the pool's spinning threads would take a core.
    impactobs_design::blas::single_threaded_blas();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Simulate(a) => cmd_simulate::run(a),
        Command::Lcp(a) => cmd_lcp::run(a),
        Command::Design(a) => cmd_design::run(a),
        Command::Compare(a) => cmd_compare::run(a),
        Command::Fmu(a) => cmd_fmu::run(a),
        Command::Identify(a) => cmd_identify::run(a),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(msg) => {
            eprintln!("impactobs: error: {}", msg);
            ExitCode::from(2)
        }
    }
}

