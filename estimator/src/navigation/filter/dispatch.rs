//! Run-time choice of a kernel's AVX2 build (the `dispatched_kernel!` macro), written once for every
//! filter kernel that has one.

/// A kernel compiled twice, for baseline x86-64 (SSE2: two f64 lanes) and with AVX2 enabled
/// (four lanes), the second chosen at run time where the CPU has it
/// (`is_x86_feature_detected!`, one cached load): the project's binaries stay portable to any
/// x86-64 (no global `target-cpu`). AVX2 alone does not enable FMA, and Rust never contracts
/// a multiply and an add into one, so both versions do the same IEEE operations on every
/// element and give the same bits; only the number of elements per instruction differs
/// (BENCHMARKS.md, session 17: the filters' kernels ran at about six instructions per
/// multiply-add on SSE2). The body must be safe code; the kernels' bit-for-bit tests run
/// the AVX2 version on an AVX2 machine against nalgebra's baseline build. Used by the update's
/// kernels ([`super::kalman`]), the INS discretization ([`super::discretization`]) and its IMU
/// step; a method is dispatched through a free function taking the receiver.
macro_rules! dispatched_kernel {
    (
        $(#[$attr:meta])*
        $vis:vis fn $name:ident $(<$(const $g:ident: $gty:ident),+>)? ($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block
    ) => {
        $(#[$attr])*
        $vis fn $name $(<$(const $g: $gty),+>)? ($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn body $(<$(const $g: $gty),+>)? ($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                fn wide $(<$(const $g: $gty),+>)? ($($arg: $ty),*) $(-> $ret)? {
                    body($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: `wide` is safe code compiled with AVX2 enabled; the CPU was
                    // just found to have AVX2, which is all that calling it requires.
                    #[allow(unsafe_code)]
                    let out = unsafe { wide($($arg),*) };
                    return out;
                }
            }
            body($($arg),*)
        }
    };
}
