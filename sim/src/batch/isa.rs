//! Runtime dispatch of the block step: the same source compiled for AVX2 and AVX-512 next to
//! the portable baseline, picked by what the CPU running it has (the workspace builds for
//! plain x86-64, so the docker images run anywhere; this CPU has AVX-512).
//!
//! Wider registers change no result: every lane still computes the scalar step operation for
//! operation (Rust never contracts `a * b + c` into an FMA, whatever the target features), and
//! the trig is `plant::trig`'s pure-Rust `sin_cos` and `asin`, inlined into the variant and
//! vectorised with it (no libm call). `tests.rs` checks each variant bit for bit.

use super::Block;
use std::sync::OnceLock;

/// The instruction set a block's step runs with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Isa {
    /// The build's own target (SSE2 for the default x86-64).
    Baseline,
    /// AVX2 and FMA (FMA only as an instruction set: nothing is contracted).
    Avx2,
    /// AVX-512 F, DQ and VL: one register holds the eight lanes of a block.
    Avx512,
}

impl Isa {
    /// Every variant, widest first.
    pub const ALL: [Isa; 3] = [Isa::Avx512, Isa::Avx2, Isa::Baseline];

    /// Whether this CPU can run the variant: detected once per process, then read.
    pub fn supported(self) -> bool {
        static DETECTED: OnceLock<[bool; 3]> = OnceLock::new();
        let detected = DETECTED.get_or_init(|| Isa::ALL.map(Isa::detect));
        Isa::ALL.iter().zip(detected).any(|(&isa, &yes)| isa == self && yes)
    }

    /// What the CPU says about the variant's features (`is_x86_feature_detected!`).
    fn detect(self) -> bool {
        match self {
            Isa::Baseline => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => is_x86_feature_detected!("avx2") && is_x86_feature_detected!("fma"),
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => {
                Isa::Avx2.detect()
                    && is_x86_feature_detected!("avx512f")
                    && is_x86_feature_detected!("avx512dq")
                    && is_x86_feature_detected!("avx512vl")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// The widest variant this CPU runs.
    pub fn best() -> Self {
        Isa::ALL.into_iter().find(|isa| isa.supported()).unwrap_or(Isa::Baseline)
    }

    /// `Block::step_here(k)` compiled for `self`, or for the baseline when this CPU lacks
    /// `self`'s features (one load of the detection cached by [`Isa::supported`]).
    #[allow(unsafe_code)]
    pub(super) fn step(self, block: &mut Block, k: u64) {
        #[cfg(target_arch = "x86_64")]
        if self != Isa::Baseline && self.supported() {
            // SAFETY: `supported` is true only if `is_x86_feature_detected!` found every target
            // feature of the variant on this CPU (detected once, cached in a `OnceLock`, and a
            // CPU's features do not change while the process runs), which is all a
            // `#[target_feature]` function requires of its caller.
            unsafe {
                match self {
                    Isa::Avx512 => step_avx512(block, k),
                    _ => step_avx2(block, k),
                }
            }
            return;
        }
        block.step_here(k);
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,avx512f,avx512dq,avx512vl")]
fn step_avx512(block: &mut Block, k: u64) {
    block.step_here(k);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn step_avx2(block: &mut Block, k: u64) {
    block.step_here(k);
}
