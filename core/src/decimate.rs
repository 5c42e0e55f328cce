//! Decimating a regular sample stream (a DAQ at period P) to an observer
//! step Δt = N·P: what one observer step sees of its N samples. The one
//! implementation of this, used by the LCM node (`impactobs-lcm`, which
//! places each sample on the stream's grid from its utime) and by
//! `impactobs compare --daq-rate` (which models the node's sensor).
//!
//! Step k refers to the instant t_k of grid slot kN (slot 0: the stream's
//! first sample). Its contact flags are the OR over its interval, slots
//! (kN − N, kN] (the samples it owns; step 0 owns slot 0 alone); its y and
//! f come from its window, slots kN − h ..= kN + h (h = N/2 for
//! [`Decimate::Mean`], 0 for [`Decimate::Last`]): the weighted
//! least-squares line through the window's samples, evaluated at t_k
//! (weights 1, ½ at |τ| = N/2 so that a full window is the trapezoidal
//! mean over [t_k − Δt/2, t_k + Δt/2], centred on t_k). With every sample
//! present that is their mean; with samples missing (the stream's first
//! step, gaps, the end) the line still refers to t_k, so no missing sample
//! shifts the instant a step refers to.
//!
//! A step is taken ([`Decimator`] hands its [`Window`] to the caller) when
//! its window is complete or a later slot shows it will not be; at the end
//! of the stream only when the stream reached its instant. Nothing here
//! allocates after construction.

/// What one observer step sees of its N samples.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Decimate {
    /// y and f at the step's instant t_k: the least-squares line through
    /// the samples of the window centred on t_k, evaluated at t_k (with
    /// every sample present: their trapezoidal mean).
    #[default]
    Mean,
    /// y and f of the sample at t_k (the last of the step's interval).
    Last,
}

impl Decimate {
    /// Both, in the order of the command lines' help.
    pub const ALL: [Decimate; 2] = [Decimate::Mean, Decimate::Last];

    /// Name as on the command lines (`--decimate`).
    pub fn name(self) -> &'static str {
        match self {
            Decimate::Mean => "mean",
            Decimate::Last => "last",
        }
    }

    /// The decimation called `name`.
    pub fn from_name(name: &str) -> Option<Decimate> {
        Decimate::ALL.into_iter().find(|d| d.name() == name)
    }

    /// Half-width h of a step's window in slots for N samples per step.
    pub fn half_width(self, n: u128) -> u128 {
        match self {
            Decimate::Mean => n / 2,
            Decimate::Last => 0,
        }
    }

    /// Weight (already divided by N) of the window sample `off` slots from
    /// the step's instant (|off| ≤ h).
    pub fn weight(self, off: f64, n: u128) -> f64 {
        match self {
            Decimate::Last => 1.0,
            // Trapezoid: the two ends of an even window count half.
            Decimate::Mean if 2.0 * off.abs() == n as f64 => 0.5 / n as f64,
            Decimate::Mean => 1.0 / n as f64,
        }
    }
}

/// The samples of one observer step being gathered.
#[derive(Clone, Debug, Default)]
pub struct Window {
    k: u128,
    open: bool,
    /// Σw, Σwτ, Σwτ² (τ = (slot − kN)/N, w = weight/N) and the per-channel
    /// Σw·x, Σw·τ·x of y then f.
    sw: f64,
    st: f64,
    stt: f64,
    sx: Vec<f64>,
    stx: Vec<f64>,
    tau_min: f64,
    tau_max: f64,
    /// y then f of the latest sample it owns (used when the window is empty).
    last: Vec<f64>,
    contact: Vec<bool>,
    owned: u64,
    stamp: Option<i64>,
}

impl Window {
    /// An empty window for `channels` = p + s values and m contacts.
    pub fn new(channels: usize, m: usize) -> Window {
        Window {
            sx: vec![0.0; channels],
            stx: vec![0.0; channels],
            tau_min: f64::INFINITY,
            tau_max: f64::NEG_INFINITY,
            last: vec![0.0; channels],
            contact: vec![false; m],
            ..Window::default()
        }
    }

    fn start(&mut self, k: u128) {
        self.k = k;
        self.open = true;
        self.sw = 0.0;
        self.st = 0.0;
        self.stt = 0.0;
        self.sx.iter_mut().chain(self.stx.iter_mut()).for_each(|v| *v = 0.0);
        self.tau_min = f64::INFINITY;
        self.tau_max = f64::NEG_INFINITY;
        self.contact.iter_mut().for_each(|c| *c = false);
        self.owned = 0;
        self.stamp = None;
    }

    /// Add a sample of the window at offset `tau` (in steps, |τ| ≤ ½)
    /// with weight `w` (already divided by N).
    fn add_window(&mut self, tau: f64, w: f64, y: &[f64], f: &[f64]) {
        self.sw += w;
        self.st += w * tau;
        self.stt += w * tau * tau;
        for ((a, b), x) in self.sx.iter_mut().zip(self.stx.iter_mut()).zip(y.iter().chain(f)) {
            // w ≤ 1 and |τ| ≤ ½: no sum exceeds the largest sample.
            *a += w * x;
            *b += w * tau * x;
        }
        self.tau_min = self.tau_min.min(tau);
        self.tau_max = self.tau_max.max(tau);
    }

    /// Count a sample of the step's interval (its contact flags, and the
    /// fallback value).
    fn own(&mut self, y: &[f64], f: &[f64], contact: &[bool]) {
        for (a, c) in self.contact.iter_mut().zip(contact) {
            *a |= *c;
        }
        for (a, x) in self.last.iter_mut().zip(y.iter().chain(f)) {
            *a = *x;
        }
        self.owned += 1;
    }

    /// Whether it has anything to step on.
    fn has_data(&self) -> bool {
        self.sw > 0.0 || self.owned > 0
    }

    /// Step number k (its instant is grid slot kN).
    pub fn k(&self) -> u128 {
        self.k
    }

    /// Contact flags: OR over the step's interval (t_{k−1}, t_k].
    pub fn contact(&self) -> &[bool] {
        &self.contact
    }

    /// Samples of its interval (the samples it owns).
    pub fn owned(&self) -> u64 {
        self.owned
    }

    /// The tag given with the sample at t_k, if it came.
    pub fn stamp(&self) -> Option<i64> {
        self.stamp
    }

    /// y then f at t_k into `out`: the line's value at τ = 0 (the mean
    /// when only one τ was seen); the latest owned sample when the window
    /// got no sample at all.
    pub fn value(&self, out: &mut [f64]) {
        if self.sw == 0.0 {
            out.copy_from_slice(&self.last);
            return;
        }
        let den = self.sw * self.stt - self.st * self.st;
        let line = self.tau_max > self.tau_min && den > 0.0;
        for ((o, a), b) in out.iter_mut().zip(&self.sx).zip(&self.stx) {
            *o = if line { (self.stt * a - self.st * b) / den } else { a / self.sw };
        }
    }
}

/// The steps being gathered from a stream placed slot by slot (module doc).
/// At most two steps are open at once: the one whose window a slot is in
/// and the one that owns it.
#[derive(Clone, Debug, Default)]
pub struct Decimator {
    decimate: Decimate,
    n: u128,
    half: u128,
    steps: [Window; 2],
}

impl Decimator {
    /// A decimator of p outputs, s inputs and m contacts, one step per
    /// sample until [`Decimator::set_factor`].
    pub fn new(decimate: Decimate, p: usize, s: usize, m: usize) -> Decimator {
        Decimator { decimate, n: 1, half: 0, steps: [Window::new(p + s, m), Window::new(p + s, m)] }
    }

    /// Samples per observer step N (at least 1); call before any sample.
    pub fn set_factor(&mut self, n: u64) {
        self.n = n.max(1) as u128;
        self.half = self.decimate.half_width(self.n);
    }

    /// N.
    pub fn factor(&self) -> u64 {
        self.n as u64
    }

    /// The decimation.
    pub fn decimate(&self) -> Decimate {
        self.decimate
    }

    fn oldest_open(&self) -> Option<usize> {
        match (self.steps[0].open, self.steps[1].open) {
            (true, true) => Some(if self.steps[0].k < self.steps[1].k { 0 } else { 1 }),
            (true, false) => Some(0),
            (false, true) => Some(1),
            _ => None,
        }
    }

    /// Close accumulator `i`; `take` gets it when it holds anything.
    fn close(&mut self, i: usize, take: &mut dyn FnMut(&Window)) {
        let st = &mut self.steps[i];
        st.open = false;
        if st.has_data() {
            take(st);
        }
    }

    /// The accumulator of step `k`, started if it is not open.
    fn step_slot(&mut self, k: u128, take: &mut dyn FnMut(&Window)) -> usize {
        let i = (k & 1) as usize;
        if self.steps[i].open && self.steps[i].k != k {
            // Cannot happen (older steps are closed first); keep the order anyway.
            self.close(i, take);
        }
        if !self.steps[i].open {
            self.steps[i].start(k);
        }
        i
    }

    /// Take (in step order) the open steps whose window ended before
    /// `slot`: call before [`Decimator::add`] of a sample at `slot`.
    pub fn close_before(&mut self, slot: u128, take: &mut dyn FnMut(&Window)) {
        while let Some(i) = self.oldest_open() {
            if self.steps[i].k.saturating_mul(self.n).saturating_add(self.half) >= slot {
                break;
            }
            self.close(i, take);
        }
    }

    /// The sample (y, f, contact) at grid slot `slot` (slots increase;
    /// after [`Decimator::close_before`] of it): into the windows it
    /// belongs to and the step it owns; the step whose window it completes
    /// is taken. `tag` is kept by the step at whose instant the slot lies
    /// ([`Window::stamp`]; the node's utime).
    pub fn add(&mut self, slot: u128, tag: i64, y: &[f64], f: &[f64], contact: &[bool], take: &mut dyn FnMut(&Window)) {
        let (n, h) = (self.n, self.half);
        let first = slot.saturating_sub(h).div_ceil(n);
        let last = slot.saturating_add(h) / n;
        for k in first..=last {
            let i = self.step_slot(k, take);
            let at = k.saturating_mul(n);
            let off = slot as f64 - at as f64;
            let w = self.decimate.weight(off, n);
            self.steps[i].add_window(off / n as f64, w, y, f);
            if at == slot {
                self.steps[i].stamp = Some(tag);
            }
        }
        let owner = slot.div_ceil(n);
        let i = self.step_slot(owner, take);
        self.steps[i].own(y, f, contact);
        if slot >= h && (slot - h) % n == 0 {
            let i = (((slot - h) / n) & 1) as usize;
            if self.steps[i].open {
                self.close(i, take);
            }
        }
    }

    /// End of the stream (or a restart) with `reached` the last slot
    /// placed (None: none): take the open steps whose instant the stream
    /// reached; the others are discarded and their samples returned
    /// (the unfinished last interval).
    pub fn close_all(&mut self, reached: Option<u128>, take: &mut dyn FnMut(&Window)) -> u64 {
        let mut unstepped = 0;
        for _ in 0..2 {
            let Some(i) = self.oldest_open() else { break };
            if reached.is_some_and(|r| r >= self.steps[i].k.saturating_mul(self.n)) {
                self.close(i, take);
            } else {
                unstepped += self.steps[i].owned;
                self.steps[i].open = false;
            }
        }
        unstepped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Steps of a regular stream x_j = a + b·j (y only) through a decimator.
    fn steps(d: Decimate, n: u64, samples: u128) -> Vec<(u128, f64, u64, Option<i64>)> {
        let mut dec = Decimator::new(d, 1, 0, 1);
        dec.set_factor(n);
        let mut out = Vec::new();
        let mut v = [0.0];
        let mut take = |w: &Window| {
            w.value(&mut v);
            out.push((w.k(), v[0], w.owned(), w.stamp()));
        };
        for j in 0..samples {
            dec.close_before(j, &mut take);
            dec.add(j, j as i64, &[2.0 + 0.5 * j as f64], &[], &[j % 7 == 0], &mut take);
        }
        let left = dec.close_all(samples.checked_sub(1), &mut take);
        assert_eq!(left, 0);
        out
    }

    #[test]
    fn a_line_is_read_at_each_step_instant_whatever_the_window() {
        for d in Decimate::ALL {
            for n in [1u64, 2, 3, 20] {
                let s = steps(d, n, 5 * n as u128 + 1);
                assert_eq!(s.len(), 6, "{:?} N = {}", d, n);
                for (i, &(k, v, owned, stamp)) in s.iter().enumerate() {
                    assert_eq!(k, i as u128);
                    let j = k * n as u128;
                    assert!((v - (2.0 + 0.5 * j as f64)).abs() < 1e-12, "{:?} N = {} step {}: {}", d, n, k, v);
                    assert_eq!(owned, if k == 0 { 1 } else { n });
                    assert_eq!(stamp, Some(j as i64));
                }
            }
        }
    }

    #[test]
    fn a_full_mean_window_is_the_trapezoidal_mean() {
        let mut dec = Decimator::new(Decimate::Mean, 1, 0, 0);
        dec.set_factor(4);
        let x = |j: u128| ((j * 7919) % 13) as f64;
        let mut got = Vec::new();
        let mut v = [0.0];
        for j in 0..=10u128 {
            let mut take = |w: &Window| {
                w.value(&mut v);
                got.push((w.k(), v[0]));
            };
            dec.close_before(j, &mut take);
            dec.add(j, 0, &[x(j)], &[], &[], &mut take);
        }
        // Step 1: slots 2..=6, ends at ½.
        let want = (0.5 * x(2) + x(3) + x(4) + x(5) + 0.5 * x(6)) / 4.0;
        let (k, v) = got[1];
        assert_eq!(k, 1);
        assert!((v - want).abs() < 1e-12, "{} vs {}", v, want);
    }

    #[test]
    fn names_round_trip() {
        for d in Decimate::ALL {
            assert_eq!(Decimate::from_name(d.name()), Some(d));
        }
        assert_eq!(Decimate::from_name("median"), None);
    }
}
