//! `impactobs-lcm`: the observer as an LCM node, and offline log replay.

use clap::{Args, Parser};
use impactobs_lcm::config::ObserverArgs;
use impactobs_lcm::lcm::{Lcm, LcmError};
use impactobs_lcm::live;
use impactobs_lcm::node::{self, Decimate, Node, Stats};
use impactobs_lcm::numfmt::num;
use impactobs_lcm::outfile;
use impactobs_lcm::replay::{self, ReplayReport};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};

/// The live node. `impactobs-lcm replay ...` is parsed by [`ReplayCli`].
#[derive(Parser)]
#[command(
    name = "impactobs-lcm",
    version,
    about = "Run an impactobs observer as an LCM node: one state_estimate_t per observer step (per measurement_t, or per N of them when dt is N sampling periods)",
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
    /// When dt is N sampling periods of the stream: step on the mean of y
    /// and f over the N samples, or on the last one (contact flags are
    /// OR-ed either way).
    #[arg(long, value_enum, default_value_t = Decimate::Mean)]
    decimate: Decimate,
}

fn queue_capacity(s: &str) -> Result<i32, String> {
    match s.trim().parse::<i64>() {
        Ok(n) if (1..=i32::MAX as i64).contains(&n) => Ok(n as i32),
        Ok(n) => Err(format!("{} messages: the queue must hold at least 1 (and at most {}); e.g. 20000 = 1 s at 20 kHz", n, i32::MAX)),
        Err(_) => Err(format!("`{}` is not a whole number of messages (at least 1; e.g. 20000 = 1 s at 20 kHz)", s)),
    }
}

#[derive(Args, Clone)]
struct LiveArgs {
    #[command(flatten)]
    common: Common,
    /// LCM provider URL (default: liblcm's, i.e. $LCM_DEFAULT_URL or udpm).
    #[arg(long, value_name = "URL", default_value = "")]
    lcm_url: String,
    /// Messages that may wait for the observer; one that arrives when the
    /// queue is full is dropped and counted as queue_full (at 20 kHz,
    /// 20000 is one second of backlog).
    #[arg(long, value_name = "N", default_value_t = 20000, value_parser = queue_capacity, allow_hyphen_values = true)]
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

fn stop_flag() -> Result<Arc<AtomicBool>, String> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop)).map_err(|e| format!("cannot install signal handler: {}", e))?;
    }
    Ok(stop)
}

/// The one output-file policy (`outfile`): no output is an input or
/// another output; checked before anything is built or written.
fn check_files(c: &Common, replay: Option<(&Path, &Path)>) -> Result<(), String> {
    let mut inputs: Vec<(&str, &Path)> = vec![("--model", c.obs.model.as_path())];
    if let Some(g) = &c.obs.gains {
        inputs.push(("--gains", g.as_path()));
    }
    let mut outputs: Vec<(&str, &Path)> = Vec::new();
    if let Some((input, output)) = replay {
        inputs.push(("--input", input));
        outputs.push(("--output", output));
    }
    if let Some(s) = &c.summary {
        outputs.push(("--summary", s.as_path()));
    }
    outfile::check_distinct(&inputs, &outputs)
}

fn make_node(c: &Common) -> Result<(Arc<Mutex<Node>>, String), String> {
    let (model, cfg) = c.obs.build()?;
    let mut node = Node::new(&model, &cfg, c.decimate)?;
    node.set_quiet(c.quiet);
    let gains = if !cfg.kind.is_passivity_type() {
        String::new()
    } else if cfg.gains.p.is_empty() {
        ", gains UNCERTIFIED (no certificate P)".to_string()
    } else {
        ", gains certified".to_string()
    };
    let what = format!("{} observer, dt {} s, model `{}`{}", cfg.kind.name(), num(cfg.dt), model.name, gains);
    Ok((Arc::new(Mutex::new(node)), what))
}

fn finish(c: &Common, node: &Arc<Mutex<Node>>, replay: Option<&ReplayReport>) -> Result<(), String> {
    let stats: Stats = node.lock().unwrap_or_else(|p| p.into_inner()).stats().clone();
    eprint!("impactobs-lcm: summary: {}", stats.summary());
    if let Some(r) = replay {
        eprint!("impactobs-lcm: {}", r.summary());
    }
    if let Some(path) = &c.summary {
        let mut j = stats.to_json();
        if let Some(r) = replay {
            j["replay"] = r.to_json();
        }
        let text = serde_json::to_string_pretty(&j).unwrap() + "\n";
        outfile::write_whole(path, text.as_bytes())?;
    }
    Ok(())
}

fn fatal(node: &Arc<Mutex<Node>>) -> Option<String> {
    node.lock().unwrap_or_else(|p| p.into_inner()).fatal().map(str::to_string)
}

/// Ok(true): complete; Ok(false): finished with losses (exit status 1),
/// as a replay: every message dropped (also those that found the queue
/// full, see `live`), missing in a utime gap or not published counts.
fn run_live(a: LiveArgs) -> Result<bool, String> {
    let c = &a.common;
    check_files(c, None)?;
    let (node, what) = make_node(c)?;
    let stop = stop_flag()?;
    let mut lcm = Lcm::new(&a.lcm_url).map_err(|e| e.to_string())?;
    let mut live = live::start(&mut lcm, &node, &c.in_channel, &c.out_channel, a.queue_capacity as usize).map_err(|e| e.to_string())?;
    let url = if a.lcm_url.is_empty() { "liblcm default URL" } else { a.lcm_url.as_str() };
    eprintln!(
        "impactobs-lcm: {}; listening on {} -> {} ({}, queue of {} message(s))",
        what, c.in_channel, c.out_channel, url, a.queue_capacity
    );
    while !stop.load(Ordering::Relaxed) {
        match lcm.handle_timeout(100) {
            Ok(_) => {}
            Err(LcmError::CallbackPanicked(ch)) => return Err(format!("internal error while handling `{}`", ch)),
            Err(e) => return Err(e.to_string()),
        }
        if live.worker_ended() {
            // Only a panic ends the worker before the queue is closed.
            let e = live.stop().err().unwrap_or_else(|| "internal error: the observer thread ended".into());
            let _ = finish(c, &node, None);
            return Err(e);
        }
        if let Some(e) = fatal(&node) {
            let _ = live.stop();
            let _ = finish(c, &node, None);
            return Err(e);
        }
    }
    eprintln!("impactobs-lcm: stopping on signal");
    // The worker steps what waits in the queue, then ends.
    if let Err(e) = live.stop() {
        let _ = finish(c, &node, None);
        return Err(e);
    }
    // Step and publish what the node still holds.
    node::finish_on(&lcm, &node, &c.out_channel).map_err(|e| e.to_string())?;
    drop(live);
    drop(lcm);
    finish(c, &node, None)?;
    let n = node.lock().unwrap_or_else(|p| p.into_inner());
    let st = n.stats();
    if st.missed > 0 {
        // Messages dropped as queue_full leave utime gaps too; the rest
        // were lost before the node received them.
        eprintln!(
            "impactobs-lcm: {} sample(s) missing in utime gaps ({} message(s) dropped as queue_full, see --queue-capacity; anything more was lost on the network or in the socket buffer)",
            st.missed,
            st.dropped(node::DropReason::QueueFull)
        );
    }
    if !st.complete() {
        eprintln!("impactobs-lcm: incomplete: {} (exit status 1)", st.losses());
        return Ok(false);
    }
    Ok(true)
}

fn run_replay(a: ReplayArgs) -> Result<bool, String> {
    let c = &a.common;
    check_files(c, Some((&a.input, &a.output)))?;
    let (node, what) = make_node(c)?;
    let stop = stop_flag()?;
    lcm_channel_ok(&c.in_channel)?;
    lcm_channel_ok(&c.out_channel)?;
    eprintln!("impactobs-lcm: {}; replaying {} -> {}", what, a.input.display(), a.output.display());
    let report = {
        let mut n = node.lock().unwrap_or_else(|p| p.into_inner());
        replay::replay(&a.input, &a.output, &mut n, &c.in_channel, &c.out_channel, &stop, c.quiet)
    };
    let report = match report {
        Ok(r) => r,
        Err(e) => {
            // The summary only when the node saw data (e.g. a period that
            // does not fit dt), not for files that could not be opened.
            if node.lock().unwrap_or_else(|p| p.into_inner()).stats().received > 0 {
                let _ = finish(c, &node, None);
            }
            return Err(e);
        }
    };
    finish(c, &node, Some(&report))?;
    if !report.complete() {
        eprintln!("impactobs-lcm: replay incomplete: {} (exit status 1)", report.losses());
        return Ok(false);
    }
    Ok(true)
}

fn lcm_channel_ok(name: &str) -> Result<(), String> {
    impactobs_lcm::lcm::channel(name).map(|_| ()).map_err(|e| e.to_string())
}

fn main() -> ExitCode {
    // A spinning BLAS pool would compete with the node for a core.
    impactobs_design::blas::single_threaded_blas();
    let args: Vec<std::ffi::OsString> = std::env::args_os().collect();
    let res = if args.get(1).is_some_and(|a| a == "replay") {
        let rest = std::iter::once(args[0].clone()).chain(args[2..].iter().cloned());
        run_replay(ReplayCli::parse_from(rest).replay)
    } else {
        run_live(LiveCli::parse_from(args).live)
    };
    match res {
        Ok(true) => ExitCode::SUCCESS,
        Ok(false) => ExitCode::from(1),
        Err(e) => {
            eprintln!("impactobs-lcm: error: {}", e);
            ExitCode::from(2)
        }
    }
}
