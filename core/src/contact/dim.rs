//! Compile-time or run-time dimensions for the small-model kernels.

/// A dimension known at compile time (`Fix<N>`, so small-model kernels
/// unroll and lose their bounds checks) or at run time (`Dyn`).
pub(crate) trait Dim: Copy {
    fn get(self) -> usize;
}
#[derive(Clone, Copy)]
pub(crate) struct Fix<const N: usize>;
impl<const N: usize> Dim for Fix<N> {
    #[inline(always)]
    fn get(self) -> usize {
        N
    }
}
#[derive(Clone, Copy)]
pub(crate) struct Dyn(pub usize);
impl Dim for Dyn {
    #[inline(always)]
    fn get(self) -> usize {
        self.0
    }
}

/// Calls `$body` with `$d` bound to the dimension `$n` as a `Dim`,
/// monomorphised for n <= 4.
macro_rules! with_dim {
    ($n:expr, $d:ident => $body:expr) => {
        match $n {
            1 => { let $d = $crate::contact::dim::Fix::<1>; $body }
            2 => { let $d = $crate::contact::dim::Fix::<2>; $body }
            3 => { let $d = $crate::contact::dim::Fix::<3>; $body }
            4 => { let $d = $crate::contact::dim::Fix::<4>; $body }
            n => { let $d = $crate::contact::dim::Dyn(n); $body }
        }
    };
}
pub(crate) use with_dim;
