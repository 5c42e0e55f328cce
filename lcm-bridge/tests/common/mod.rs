//! Shared test support: lcm-gen peers built with the cc crate, a private
//! network namespace for udpm, the oscillator measurement stream and the
//! in-process observer reference.
#![allow(dead_code)]

use impactobs_core::excitation::Chapter7Excitation;
use impactobs_core::model::Model;
use impactobs_core::observer::{self, ObserverConfig, Sample};
use impactobs_core::paoli_schatzman::PaoliSchatzman;
use impactobs_lcm::node::Decimate;
use impactobs_lcm::Measurement;
use std::ffi::OsStr;
use std::fs::File;
use std::io::{BufRead, BufReader, Write};
use std::os::fd::AsRawFd;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub fn manifest_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

pub fn peers_src() -> PathBuf {
    manifest_dir().join("tests/peers")
}

pub fn node_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_impactobs-lcm"))
}

/// The project's Python venv (made by `make setup`), with PyPI lcm.
pub fn python() -> PathBuf {
    let py = manifest_dir().join("../.venv/bin/python");
    let ok = Command::new(&py).args(["-c", "import lcm"]).status().map(|s| s.success()).unwrap_or(false);
    assert!(ok, "{} with the PyPI `lcm` package is needed: run `make setup`", py.display());
    py
}

fn run_ok(cmd: &mut Command) {
    let what = std::iter::once(cmd.get_program())
        .chain(cmd.get_args())
        .map(|a| a.to_string_lossy().into_owned())
        .collect::<Vec<_>>()
        .join(" ");
    let out = cmd.output().unwrap_or_else(|e| panic!("cannot run {}: {}", what, e));
    assert!(
        out.status.success(),
        "{} failed ({}): {}\n{}",
        what,
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// lcm-gen's C, C++ and Python output for lcmtypes/*.lcm, and peer
/// programs compiled against it (all in one temporary directory).
pub struct Peers {
    pub dir: tempfile::TempDir,
    generated_c: Vec<PathBuf>,
}

impl Peers {
    pub fn generate() -> Peers {
        Self::generate_from(&manifest_dir().join("lcmtypes"))
    }

    /// lcm-gen's output for the `.lcm` files of `types_dir`.
    pub fn generate_from(types_dir: &Path) -> Peers {
        let dir = tempfile::tempdir().unwrap();
        let mut lcm_files: Vec<PathBuf> = std::fs::read_dir(types_dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "lcm"))
            .collect();
        lcm_files.sort();
        let d = dir.path();
        run_ok(
            Command::new("lcm-gen")
                .args(["-c", "--c-cpath"])
                .arg(d)
                .arg("--c-hpath")
                .arg(d)
                .args(["-x", "--cpp-hpath"])
                .arg(d)
                .args(["-p", "--ppath"])
                .arg(d)
                .args(&lcm_files),
        );
        let mut generated_c: Vec<PathBuf> = std::fs::read_dir(d)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|x| x == "c"))
            .collect();
        generated_c.sort();
        assert!(!generated_c.is_empty(), "lcm-gen wrote no C sources");
        Peers { dir, generated_c }
    }

    pub fn path(&self) -> &Path {
        self.dir.path()
    }

    /// lcm-gen's generated C sources.
    pub fn generated_c(&self) -> Vec<PathBuf> {
        self.generated_c.clone()
    }

    fn compiler(cpp: bool) -> cc::Tool {
        let target = env!("IMPACTOBS_LCM_TARGET");
        cc::Build::new()
            .cpp(cpp)
            .target(target)
            .host(target)
            .opt_level(2)
            .debug(false)
            .cargo_metadata(false)
            .get_compiler()
    }

    /// Compile `sources` (plus the generated C code for C programs) into an
    /// executable linked with liblcm.
    pub fn build(&self, name: &str, sources: &[PathBuf], cpp: bool) -> PathBuf {
        let out = self.path().join(name);
        let mut cmd = Self::compiler(cpp).to_command();
        cmd.args(sources);
        if !cpp {
            cmd.args(self.generated_c());
        } else {
            cmd.arg("-std=c++11");
        }
        cmd.arg("-I").arg(self.path()).arg("-I").arg(peers_src()).arg("-o").arg(&out).args(["-llcm", "-lpthread"]);
        run_ok(&mut cmd);
        out
    }

    pub fn build_peer(&self, file: &str) -> PathBuf {
        let cpp = file.ends_with(".cpp");
        let name = file.rsplit_once('.').unwrap().0;
        self.build(name, &[peers_src().join(file)], cpp)
    }
}

/// Kills the process when dropped (tests never leave children behind).
pub struct Proc {
    pub child: Child,
    pub name: String,
}

impl Proc {
    pub fn spawn(name: &str, cmd: &mut Command) -> Proc {
        let child = cmd.spawn().unwrap_or_else(|e| panic!("cannot start {}: {}", name, e));
        Proc { child, name: name.to_string() }
    }

    pub fn pid(&self) -> i32 {
        self.child.id() as i32
    }

    pub fn signal(&self, sig: i32) {
        // SAFETY: our own child's pid.
        unsafe { libc::kill(self.pid(), sig) };
    }

    /// Wait up to `timeout` for exit; panics (after killing) on timeout.
    pub fn wait(&mut self, timeout: Duration) -> std::process::ExitStatus {
        let t0 = Instant::now();
        loop {
            if let Some(st) = self.child.try_wait().unwrap() {
                return st;
            }
            if t0.elapsed() > timeout {
                let _ = self.child.kill();
                let _ = self.child.wait();
                panic!("{} did not exit within {:?}", self.name, timeout);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Read stdout or stderr lines until one contains `needle` (or fail).
    pub fn wait_for_line<R: std::io::Read>(name: &str, r: &mut BufReader<R>, needle: &str, timeout: Duration) -> Vec<String> {
        let t0 = Instant::now();
        let mut seen = Vec::new();
        loop {
            let mut line = String::new();
            let n = r.read_line(&mut line).unwrap_or(0);
            if n == 0 {
                panic!("{} ended before printing `{}`; output so far: {:?}", name, needle, seen);
            }
            let found = line.contains(needle);
            seen.push(line.trim_end().to_string());
            if found {
                return seen;
            }
            assert!(t0.elapsed() < timeout, "{} did not print `{}` in time: {:?}", name, needle, seen);
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// A private network namespace with multicast routed over its loopback,
/// held open by a sleeping process. Children and threads enter it with
/// setns(2).
pub struct Netns {
    holder: Proc,
    ns: File,
}

impl Netns {
    /// None (after saying why) only when the namespace cannot be made for
    /// lack of privileges; any other failure fails the test.
    pub fn new() -> Option<Netns> {
        let script = "ip link set lo up && ip link set lo multicast on && \
                      ip route add 224.0.0.0/4 dev lo && echo ready && exec sleep 100000";
        let mut cmd = Command::new("unshare");
        cmd.args(["-n", "sh", "-c", script]).stdout(Stdio::piped()).stderr(Stdio::piped());
        let mut holder = Proc::spawn("unshare", &mut cmd);
        let mut out = BufReader::new(holder.child.stdout.take().unwrap());
        let mut line = String::new();
        let _ = out.read_line(&mut line);
        if line.trim() != "ready" {
            let _ = holder.child.kill();
            let mut err = String::new();
            let _ = std::io::Read::read_to_string(holder.child.stderr.as_mut().unwrap(), &mut err);
            // SAFETY: geteuid has no preconditions.
            let root = unsafe { libc::geteuid() } == 0;
            // Without privileges the udpm tests cannot run at all; that is only
            // accepted when asked for explicitly, never silently.
            let opted_out = std::env::var_os("IMPACTOBS_SKIP_NETNS").is_some();
            if !root && opted_out && (err.contains("Operation not permitted") || err.contains("Permission denied")) {
                eprintln!("SKIPPED (IMPACTOBS_SKIP_NETNS set): no network namespace without privileges (unshare -n: {})", err.trim());
                return None;
            }
            panic!("cannot set up a network namespace for the udpm tests: {}", err.trim());
        }
        let ns = File::open(format!("/proc/{}/ns/net", holder.pid())).unwrap();
        Some(Netns { holder, ns })
    }

    /// A command that runs inside the namespace.
    pub fn command(&self, program: impl AsRef<OsStr>) -> Command {
        let mut cmd = Command::new(program);
        let fd = self.ns.as_raw_fd();
        // SAFETY: only async-signal-safe setns between fork and exec.
        unsafe {
            cmd.pre_exec(move || {
                if libc::setns(fd, libc::CLONE_NEWNET) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
        cmd
    }

    /// Run `f` on a thread inside the namespace (sockets it creates live there).
    pub fn run<R: Send, F: FnOnce() -> R + Send>(&self, f: F) -> R {
        let fd = self.ns.as_raw_fd();
        std::thread::scope(|s| {
            s.spawn(move || {
                // SAFETY: changes this thread's network namespace only.
                let rc = unsafe { libc::setns(fd, libc::CLONE_NEWNET) };
                assert_eq!(rc, 0, "setns: {}", std::io::Error::last_os_error());
                f()
            })
            .join()
            .unwrap()
        })
    }
}

impl Netns {
    /// Like [`Netns::run`], on a detached thread (join it before dropping self).
    pub fn spawn<R: Send + 'static, F: FnOnce() -> R + Send + 'static>(&self, f: F) -> std::thread::JoinHandle<R> {
        // SAFETY: dup of an fd we own; the thread closes its copy.
        let fd = unsafe { libc::dup(self.ns.as_raw_fd()) };
        assert!(fd >= 0);
        std::thread::spawn(move || {
            // SAFETY: changes this thread's network namespace only.
            let rc = unsafe { libc::setns(fd, libc::CLONE_NEWNET) };
            unsafe { libc::close(fd) };
            assert_eq!(rc, 0, "setns: {}", std::io::Error::last_os_error());
            f()
        })
    }
}

impl Drop for Netns {
    fn drop(&mut self) {
        let _ = self.holder.child.kill();
        let _ = self.holder.child.wait();
    }
}

pub const UDPM_URL: &str = "udpm://239.255.76.67:7667?ttl=0";

/// The chapter-7 oscillator under the (7.9) excitation, simulated by the
/// core's Paoli–Schatzman stepper at `dt` from the §7.5 initial state;
/// sample k at t_k = k·dt: y = G x_k, f_k, contact flags of the step that
/// ended at t_k; utime = k·dt in µs.
pub fn oscillator_stream(model: &Model, dt: f64, n: usize) -> Vec<Measurement> {
    let mut ps = PaoliSchatzman::new(model, dt).unwrap();
    let nd = model.dof();
    let mut q0 = vec![0.0; nd];
    let mut u0 = vec![0.0; nd];
    q0[..2].copy_from_slice(&[1.88e-3, -4.19e-3]);
    u0[..2].copy_from_slice(&[0.26, 0.87]);
    ps.set_state(&q0, &u0).unwrap();
    let exc = Chapter7Excitation::default();
    let g = &model.output;
    let (p, s, m) = (model.num_outputs(), model.num_inputs(), model.num_constraints());
    let mut out = Vec::with_capacity(n);
    for k in 0..n {
        let t = k as f64 * dt;
        let mut x = ps.q().to_vec();
        x.extend_from_slice(ps.u());
        let y: Vec<f64> = (0..p).map(|i| (0..2 * nd).map(|j| g[(i, j)] * x[j]).sum()).collect();
        let mut f = vec![0.0; s];
        if s > 0 {
            f[0] = exc.force(t);
        }
        let contact: Vec<bool> = (0..m).map(|j| k > 0 && ps.contact(j)).collect();
        out.push(Measurement {
            utime: (k as f64 * dt * 1e6).round() as i64,
            num_outputs: p as i32,
            y,
            num_inputs: s as i32,
            f: f.clone(),
            num_contacts: m as i32,
            contact,
        });
        ps.step(&f).unwrap();
    }
    out
}

/// The measurement file format that tests/peers/meas_file.h reads.
pub fn write_stream_file(path: &Path, msgs: &[Measurement]) {
    let (p, s, m) = (msgs[0].y.len(), msgs[0].f.len(), msgs[0].contact.len());
    let mut b = Vec::new();
    b.extend_from_slice(b"IOBSMEAS");
    for v in [p as i32, s as i32, m as i32, 0] {
        b.extend_from_slice(&v.to_ne_bytes());
    }
    b.extend_from_slice(&(msgs.len() as i64).to_ne_bytes());
    for x in msgs {
        b.extend_from_slice(&x.utime.to_ne_bytes());
        for v in x.y.iter().chain(&x.f) {
            b.extend_from_slice(&v.to_ne_bytes());
        }
        b.extend(x.contact.iter().map(|&c| c as u8));
    }
    File::create(path).unwrap().write_all(&b).unwrap();
}

/// One estimate as the peers record it.
#[derive(Clone, Debug, PartialEq)]
pub struct Rec {
    pub utime: i64,
    pub seq: i64,
    pub observer: i32,
    pub offset: i32,
    pub missed: i32,
    pub dropped: i64,
    pub q: Vec<f64>,
    pub u: Vec<f64>,
}

impl Rec {
    pub fn from_estimate(e: &impactobs_lcm::StateEstimate) -> Rec {
        Rec {
            utime: e.utime,
            seq: e.seq,
            observer: e.observer as i32,
            offset: e.estimate_offset as i32,
            missed: e.missed,
            dropped: e.dropped,
            q: e.q.clone(),
            u: e.u.clone(),
        }
    }
}

/// Parse the subscribers' output files.
pub fn read_recs(path: &Path, n_dof: usize) -> Vec<Rec> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {}", path.display(), e));
    text.lines()
        .map(|l| {
            let t: Vec<&str> = l.split_whitespace().collect();
            assert_eq!(t.len(), 6 + 2 * n_dof, "bad line in {}: {}", path.display(), l);
            let f = |i: usize| -> f64 { t[i].parse().unwrap() };
            Rec {
                utime: t[0].parse().unwrap(),
                seq: t[1].parse().unwrap(),
                observer: t[2].parse().unwrap(),
                offset: t[3].parse().unwrap(),
                missed: t[4].parse().unwrap(),
                dropped: t[5].parse().unwrap(),
                q: (0..n_dof).map(|i| f(6 + i)).collect(),
                u: (0..n_dof).map(|i| f(6 + n_dof + i)).collect(),
            }
        })
        .collect()
}

/// The in-process observer (built with the same configuration) on the
/// same samples: (utime, q̂, û) after each step.
pub fn reference(model: &Model, cfg: &ObserverConfig, msgs: &[Measurement]) -> Vec<(i64, Vec<f64>, Vec<f64>)> {
    let mut obs = observer::build(model, cfg).unwrap();
    msgs.iter()
        .map(|m| {
            obs.step(&Sample { y: &m.y, f: &m.f, contact: &m.contact }).unwrap();
            (m.utime, obs.q_hat().to_vec(), obs.u_hat().to_vec())
        })
        .collect()
}

/// Exact equality of recorded estimates with the reference, sample by sample.
pub fn assert_matches_reference(who: &str, recs: &[Rec], reference: &[(i64, Vec<f64>, Vec<f64>)]) {
    assert_eq!(recs.len(), reference.len(), "{}: received {} estimates, expected {}", who, recs.len(), reference.len());
    for (k, (r, (t, q, u))) in recs.iter().zip(reference).enumerate() {
        assert_eq!(r.utime, *t, "{}: estimate {} has utime {}, expected {}", who, k, r.utime, t);
        assert_eq!(r.seq, k as i64, "{}: estimate {} has seq {}", who, k, r.seq);
        assert_eq!(&r.q, q, "{}: q̂ differs from the in-process observer at sample {}", who, k);
        assert_eq!(&r.u, u, "{}: û differs from the in-process observer at sample {}", who, k);
    }
}

pub fn thesis_model_file(dir: &Path) -> (PathBuf, Model) {
    let path = dir.join("thesis-oscillator.toml");
    std::fs::write(&path, impactobs_core::model::THESIS_OSCILLATOR_TOML).unwrap();
    let model = Model::from_file(&path).unwrap();
    (path, model)
}

pub fn summary_json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("summary {}: {}", path.display(), e));
    serde_json::from_str(&text).unwrap()
}

/// Explicit decimation, independent of the node's incremental grid: the
/// sample at utime t is slot (t − t0)/period (whole multiples in these
/// streams); step k is slot kN at t_k = t0 + kN·period, owns the slots of
/// (kN − N, kN] (contact flags OR-ed) and takes y and f from its window
/// kN − h ..= kN + h (h = N/2 for mean, 0 for last; weights 1, ½ at
/// |τ| = N/2): the weighted least-squares line through them at t_k (their
/// mean when one slot), else the latest owned sample. A step is taken when
/// it has a sample and the stream reached slot kN.
pub fn decimate_explicitly(msgs: &[Measurement], period_us: i64, n: i64, d: Decimate) -> Vec<Measurement> {
    let t0 = msgs[0].utime;
    let slot = |m: &Measurement| {
        assert_eq!((m.utime - t0) % period_us, 0);
        (m.utime - t0) / period_us
    };
    let end = slot(msgs.last().unwrap());
    let h = if d == Decimate::Mean { n / 2 } else { 0 };
    let mut out = Vec::new();
    for k in 0..=end / n {
        let c = k * n;
        let win: Vec<(f64, f64, &Measurement)> = msgs
            .iter()
            .filter(|m| (slot(m) - c).abs() <= h)
            .map(|m| {
                let tau = (slot(m) - c) as f64;
                let w = if d == Decimate::Mean && 2 * (slot(m) - c).abs() == n { 0.5 } else { 1.0 };
                (tau, w, m)
            })
            .collect();
        let owned: Vec<&Measurement> = msgs.iter().filter(|m| slot(m) <= c && (slot(m) > c - n || (k == 0 && slot(m) == 0))).collect();
        if win.is_empty() && owned.is_empty() {
            continue;
        }
        let mut z = msgs[0].clone();
        z.utime = t0 + c * period_us;
        let value = |get: &dyn Fn(&Measurement) -> f64| -> f64 {
            if win.is_empty() {
                return get(owned.last().unwrap());
            }
            let (sw, st, stt) = win.iter().fold((0.0, 0.0, 0.0), |a, (t, w, _)| (a.0 + w, a.1 + w * t, a.2 + w * t * t));
            let (sx, stx) = win.iter().fold((0.0, 0.0), |a, (t, w, m)| (a.0 + w * get(m), a.1 + w * t * get(m)));
            let distinct = win.iter().any(|x| x.0 != win[0].0);
            if distinct {
                (stt * sx - st * stx) / (sw * stt - st * st)
            } else {
                sx / sw
            }
        };
        for i in 0..z.y.len() {
            z.y[i] = value(&|m: &Measurement| m.y[i]);
        }
        for i in 0..z.f.len() {
            z.f[i] = value(&|m: &Measurement| m.f[i]);
        }
        for j in 0..z.contact.len() {
            z.contact[j] = owned.iter().any(|m| m.contact[j]);
        }
        out.push(z);
    }
    out
}

/// The recorded estimates equal the reference's (utime, seq exactly; q̂, û
/// within `rel` of the largest reference norm: the node's sums round
/// differently).
pub fn assert_close_to_reference(who: &str, recs: &[Rec], reference: &[(i64, Vec<f64>, Vec<f64>)], rel: f64) {
    assert_eq!(recs.len(), reference.len(), "{}: received {} estimates, expected {}", who, recs.len(), reference.len());
    let scale = |f: &dyn Fn(&(i64, Vec<f64>, Vec<f64>)) -> &Vec<f64>| reference.iter().flat_map(|r| f(r).iter()).fold(0.0f64, |a, x| a.max(x.abs()));
    let (sq, su) = (scale(&|r| &r.1), scale(&|r| &r.2));
    for (k, (r, (t, q, u))) in recs.iter().zip(reference).enumerate() {
        assert_eq!(r.utime, *t, "{}: estimate {} has utime {}, expected {}", who, k, r.utime, t);
        assert_eq!(r.seq, k as i64, "{}: estimate {} has seq {}", who, k, r.seq);
        for (a, b) in r.q.iter().zip(q) {
            assert!((a - b).abs() <= rel * sq, "{}: q̂ {} vs {} at sample {}", who, a, b, k);
        }
        for (a, b) in r.u.iter().zip(u) {
            assert!((a - b).abs() <= rel * su, "{}: û {} vs {} at sample {}", who, a, b, k);
        }
    }
}
