//! The OpenBLAS thread pool that linking clarabel brings into a process.
//!
//! OpenBLAS (pthread build) starts its pool when the library is loaded,
//! and each pool thread busy-waits on `sched_yield` for about 2^28 cycles
//! (0.1 s here) before it sleeps — at every start of every program that
//! links this crate, whether or not it designs anything. That costs a core
//! for 0.1 s: half the run time of a 1e6-step `simulate` on two cores.
//! Threads do not pay here anyway: the PSD blocks are small (order ≤
//! MAX_LMI_DIM) and OpenBLAS's threads mostly wait for each other (a
//! coupled 8-DOF design on a loaded machine: 29.5 s wall for 1.3 s of CPU,
//! 7.1 s on one thread; idle, the same times either way). So programs call
//! [`single_threaded_blas`] first thing in `main`, and every SDP solve
//! calls it too (a no-op after the first call).

/// Stops the OpenBLAS pool and keeps BLAS on the calling thread; the work
/// is done once per process. Returns whether a pool was stopped by this
/// or an earlier call. The entry points are looked up at run time, so a
/// BLAS without them (another build, another vendor) is left alone.
pub fn single_threaded_blas() -> bool {
    static STOPPED: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *STOPPED.get_or_init(imp::stop_pool)
}

#[cfg(target_os = "linux")]
mod imp {
    use std::ffi::{c_int, CStr};

    fn symbol(name: &CStr) -> *mut libc::c_void {
        // SAFETY: a NUL-terminated name; RTLD_DEFAULT searches the loaded objects.
        unsafe { libc::dlsym(libc::RTLD_DEFAULT, name.as_ptr()) }
    }

    pub fn stop_pool() -> bool {
        let set = symbol(c"openblas_set_num_threads");
        let shutdown = symbol(c"blas_thread_shutdown_");
        if set.is_null() || shutdown.is_null() {
            return false;
        }
        // SAFETY: both are OpenBLAS's exported C functions of these
        // signatures (`void openblas_set_num_threads(int)`, `int
        // blas_thread_shutdown_(void)`). One thread first, so that no later
        // BLAS call starts the pool again; the shutdown joins the threads.
        unsafe {
            let set: extern "C" fn(c_int) = std::mem::transmute(set);
            let shutdown: extern "C" fn() -> c_int = std::mem::transmute(shutdown);
            set(1);
            shutdown();
        }
        true
    }
}

#[cfg(not(target_os = "linux"))]
mod imp {
    pub fn stop_pool() -> bool {
        false
    }
}
