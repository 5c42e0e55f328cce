//! `impactobs-lcm`: the observer as an LCM node, and offline log replay.

use clap::{Args, Parser};
use impactobs_lcm::config::ObserverArgs;
use impactobs_lcm::lcm::{Lcm, LcmError};
use impactobs_lcm::node::{self, Node, Stats};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// The live node. `impactobs-lcm replay ...` is parsed by [`ReplayCli`].
#[derive(Parser)]
#[command(
    name = "impactobs-lcm",
    version,
    about = "Run an impactobs observer as an LCM node: one state_estimate_t per measurement_t",
    after_help = "Offline: impactobs-lcm replay --input LOG --output LOG [observer flags] (see `impactobs-lcm replay --help`)"
)]
struct LiveCli {
    #[command(flatten)]
    live: LiveArgs,
}

#[derive(Parser)]
#[command(
    name = "impactobs-lcm replay",
    bin_name = "impactobs-lcm replay",
    version,
    about = "Run the observer over a measurement log (lcm-logger format) and write an estimate log"
)]
struct ReplayCli {
    #[command(flatten)]
    replay: ReplayArgs,
}

#[derive(Args, Clone)]
struct Common {
    #[command(flatten)]
    obs: ObserverArgs,
    /// Measurement channel.
    #[arg(long = "in", value_name = "CHANNEL", default_value = "IMPACTOBS_MEASUREMENT")]
    in_channel: String,
    /// Estimate channel.
    #[arg(long = "out", value_name = "CHANNEL", default_value = "IMPACTOBS_ESTIMATE")]
    out_channel: String,
    /// Write the end-of-run summary as JSON to this file.
    #[arg(long, value_name = "FILE")]
    summary: Option<PathBuf>,
    /// Do not log dropped messages and gaps (they are still counted).
    #[arg(long)]
    quiet: bool,
}

#[derive(Args, Clone)]
struct LiveArgs {
    #[command(flatten)]
    common: Common,
    /// LCM provider URL (default: liblcm's, i.e. $LCM_DEFAULT_URL or udpm).
    #[arg(long, value_name = "URL", default_value = "")]
    lcm_url: String,
    /// Messages liblcm may queue for the node before it drops (at 20 kHz,
    /// 20000 is one second of backlog).
    #[arg(long, value_name = "N", default_value_t = 20000)]
    queue_capacity: i32,
}

#[derive(Args, Clone)]
struct ReplayArgs {
    #[command(flatten)]
    common: Common,
    /// Measurement log (lcm-logger format).
    #[arg(long, value_name = "FILE")]
    input: PathBuf,
    /// Estimate log to write.
    #[arg(long, value_name = "FILE")]
    output: PathBuf,
}

fn file_url(path: &Path, options: &str) -> Result<String, String> {
    let abs = std::path::absolute(path).map_err(|e| format!("{}: {}", path.display(), e))?;
    let s = abs.to_str().ok_or_else(|| format!("{}: path is not UTF-8", path.display()))?;
    if s.contains(['?', '&', '=']) {
        return Err(format!("{}: liblcm's file provider cannot take paths with `?`, `&` or `=`", s));
    }
    Ok(format!("file://{}?{}", s, options))
}

fn stop_flag() -> Result<Arc<AtomicBool>, String> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).map_err(|e| format!("cannot install signal handler: {}", e))?;
    }
    Ok(stop)
}

fn make_node(c: &Common) -> Result<(Arc<Mutex<Node>>, String), String> {
    let (model, cfg) = c.obs.build()?;
    let mut node = Node::new(&model, &cfg)?;
    node.set_quiet(c.quiet);
    let gains = if !cfg.kind.is_passivity_type() {
        String::new()
    } else if cfg.gains.p.is_empty() {
        ", gains UNCERTIFIED (no certificate P)".to_string()
    } else {
        ", gains certified".to_string()
    };
    let what = format!("{} observer, dt {} s, model `{}`{}", cfg.kind.name(), cfg.dt, model.name, gains);
    Ok((Arc::new(Mutex::new(node)), what))
}

fn finish(c: &Common, node: &Arc<Mutex<Node>>) -> Result<(), String> {
    let stats: Stats = node.lock().unwrap_or_else(|p| p.into_inner()).stats().clone();
    eprint!("impactobs-lcm: summary: {}", stats.summary());
    if let Some(path) = &c.summary {
        let text = serde_json::to_string_pretty(&stats.to_json()).unwrap();
        std::fs::write(path, text + "\n").map_err(|e| format!("cannot write {}: {}", path.display(), e))?;
    }
    Ok(())
}

fn run_live(a: LiveArgs) -> Result<(), String> {
    let c = &a.common;
    let (node, what) = make_node(c)?;
    let stop = stop_flag()?;
    let mut lcm = Lcm::new(&a.lcm_url).map_err(|e| e.to_string())?;
    let sub = node::attach(&mut lcm, &node, &c.in_channel, &c.out_channel, None).map_err(|e| e.to_string())?;
    lcm.set_queue_capacity(sub, a.queue_capacity).map_err(|e| e.to_string())?;
    let url = if a.lcm_url.is_empty() { "liblcm default URL" } else { a.lcm_url.as_str() };
    eprintln!("impactobs-lcm: {}; listening on {} -> {} ({})", what, c.in_channel, c.out_channel, url);
    while !stop.load(Ordering::Relaxed) {
        match lcm.handle_timeout(100) {
            Ok(_) => {}
            Err(LcmError::CallbackPanicked(ch)) => return Err(format!("internal error while handling `{}`", ch)),
            Err(e) => return Err(e.to_string()),
        }
    }
    eprintln!("impactobs-lcm: stopping on signal");
    drop(lcm);
    finish(c, &node)
}

fn run_replay(a: ReplayArgs) -> Result<(), String> {
    let c = &a.common;
    let (node, what) = make_node(c)?;
    let stop = stop_flag()?;
    if !a.input.is_file() {
        return Err(format!("{}: no such log file", a.input.display()));
    }
    let output = Lcm::new(&file_url(&a.output, "mode=w")?)
        .map_err(|e| format!("cannot write log {}: {}", a.output.display(), e))?;
    let mut input = Lcm::new(&file_url(&a.input, "mode=r&speed=0")?)
        .map_err(|_| format!("cannot read log {} (not an LCM log, or empty)", a.input.display()))?;
    node::attach(&mut input, &node, &c.in_channel, &c.out_channel, Some(output)).map_err(|e| e.to_string())?;
    eprintln!("impactobs-lcm: {}; replaying {} -> {}", what, a.input.display(), a.output.display());
    // The file provider returns an error from lcm_handle at the end of the log.
    while !stop.load(Ordering::Relaxed) {
        match input.handle() {
            Ok(()) => {}
            Err(LcmError::Handle) => break,
            Err(LcmError::CallbackPanicked(ch)) => return Err(format!("internal error while handling `{}`", ch)),
            Err(e) => return Err(e.to_string()),
        }
    }
    // Closes the output log (the subscription owns it).
    drop(input);
    finish(c, &node)
}

fn main() -> ExitCode {
    let args: Vec<std::ffi::OsString> = std::env::args_os().collect();
    let res = if args.get(1).is_some_and(|a| a == "replay") {
        let rest = std::iter::once(args[0].clone()).chain(args[2..].iter().cloned());
        run_replay(ReplayCli::parse_from(rest).replay)
    } else {
        run_live(LiveCli::parse_from(args).live)
    };
    match res {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("impactobs-lcm: error: {}", e);
            ExitCode::from(2)
        }
    }
}
