//! Which vector instructions the hot kernels use, chosen at run time.
//!
//! The kernels are written once over lanes of [`LANES`] points, with every lane doing
//! exactly the scalar code's operations in the scalar code's order and no fused
//! multiply-add, and compiled again for each instruction set below. So the instruction set
//! changes the speed and never a bit of a result: a plan on a machine with AVX-512 is the
//! same plan as on one with SSE2 only.
//!
//! The best set the CPU has is used; `SKILLPLAN_SIMD=baseline|avx2|avx512` caps it (to
//! compare speeds, or to rule the vector code out when chasing a problem). A cap above
//! what the CPU has means what the CPU has.
//!
//! ```
//! use skillplan_core::simd::Isa;
//! let isa = Isa::active();
//! assert!(Isa::available().contains(&isa));
//! println!("kernels use {}", isa.name());
//! ```

use std::sync::OnceLock;

/// Points per kernel call: one AVX-512 register of f64, two of AVX2, four of SSE2.
pub const LANES: usize = 8;

/// An instruction set the kernels are compiled for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Isa {
    /// The target's baseline (SSE2 on x86-64; whatever the target has elsewhere).
    Baseline,
    /// AVX2 (x86-64).
    Avx2,
    /// AVX-512 F with VL (x86-64; VL lets some kernels keep 4-lane values in all 32
    /// registers, and every AVX-512 CPU but the Xeon Phi has it).
    Avx512,
}

impl Isa {
    /// The name `SKILLPLAN_SIMD` takes.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Baseline => "baseline",
            Isa::Avx2 => "avx2",
            Isa::Avx512 => "avx512",
        }
    }

    /// The set of that name.
    pub fn from_name(name: &str) -> Option<Isa> {
        [Isa::Baseline, Isa::Avx2, Isa::Avx512]
            .into_iter()
            .find(|i| i.name() == name)
    }

    /// Every set this CPU can run, the baseline first.
    pub fn available() -> Vec<Isa> {
        let mut v = vec![Isa::Baseline];
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                v.push(Isa::Avx2);
            }
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx512vl")
            {
                v.push(Isa::Avx512);
            }
        }
        v
    }

    /// The set the kernels use: the best available, capped by `SKILLPLAN_SIMD` (an
    /// unknown name there is ignored, with a warning on standard error). Decided once
    /// per process.
    pub fn active() -> Isa {
        static ACTIVE: OnceLock<Isa> = OnceLock::new();
        *ACTIVE.get_or_init(|| {
            let best = *Isa::available()
                .last()
                .expect("the baseline is always there");
            match std::env::var("SKILLPLAN_SIMD") {
                Ok(name) => match Isa::from_name(&name) {
                    Some(cap) => best.min(cap),
                    None => {
                        eprintln!(
                            "warning: SKILLPLAN_SIMD={name:?} is not baseline, avx2 or avx512; \
                             using {}",
                            best.name()
                        );
                        best
                    }
                },
                Err(_) => best,
            }
        })
    }
}

/// Defines `fn $name(isa: Isa, args..) -> R` that runs the `#[inline(always)]` kernel
/// `$kernel(args..)` compiled for `isa`: one function per instruction set with that target
/// feature enabled, the kernel inlined into each.
macro_rules! multiversion {
    ($(#[$m:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? = $kernel:path;) => {
        $(#[$m])*
        $vis fn $name(isa: $crate::simd::Isa, $($arg: $ty),*) $(-> $ret)? {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                unsafe fn avx512($($arg: $ty),*) $(-> $ret)? {
                    $kernel($($arg),*)
                }
                #[target_feature(enable = "avx2")]
                unsafe fn avx2($($arg: $ty),*) $(-> $ret)? {
                    $kernel($($arg),*)
                }
                match isa {
                    // SAFETY: an `Isa` other than the baseline comes from
                    // `Isa::available`, which found the feature on this CPU.
                    $crate::simd::Isa::Avx512 => unsafe { avx512($($arg),*) },
                    $crate::simd::Isa::Avx2 => unsafe { avx2($($arg),*) },
                    $crate::simd::Isa::Baseline => $kernel($($arg),*),
                }
            }
            #[cfg(not(target_arch = "x86_64"))]
            {
                let _ = isa;
                $kernel($($arg),*)
            }
        }
    };
}
pub(crate) use multiversion;

/// Index of the first NaN or infinite value of `x`, if any. Blocks of 64 are tested
/// without a branch per value (which the compiler vectorises), and only a block with a bad
/// value is searched: the finiteness check of large inputs costs a fraction of a pass.
///
/// ```
/// use skillplan_core::simd::first_non_finite;
/// let mut x = vec![1.0; 1000];
/// assert_eq!(first_non_finite(&x), None);
/// x[700] = f64::NAN;
/// x[900] = f64::INFINITY;
/// assert_eq!(first_non_finite(&x), Some(700));
/// ```
pub fn first_non_finite(x: &[f64]) -> Option<usize> {
    const BLOCK: usize = 64;
    for (b, block) in x.chunks(BLOCK).enumerate() {
        if block.iter().fold(false, |bad, v| bad | !v.is_finite()) {
            return block
                .iter()
                .position(|v| !v.is_finite())
                .map(|i| b * BLOCK + i);
        }
    }
    None
}
