//! Eight-lane value and mask types for the world step: one lane per world of a chunk.
//!
//! Every operation is a plain loop over the eight lanes with no branches, so after LLVM
//! unrolls it the superword-level vectoriser turns it into two SSE or one AVX instruction
//! (whichever the function it is inlined into is compiled for). Per-lane `if`s, `&&`,
//! `bool` arrays and index gathers, by contrast, keep a lane loop scalar; the world step
//! therefore expresses its predicates as `M8` masks and its choices as `select`s.
//!
//! Results are bitwise identical on every instruction set: each operation is one IEEE
//! operation per lane (no fused multiply-add: Rust never contracts `a * b + c`), and `min`,
//! `max` are defined by a comparison and a select (what `minps`/`maxps` compute), not by
//! `f32::min`'s "either zero" rule.

use std::ops::{Add, BitAnd, BitOr, Div, Mul, Neg, Not, Sub};

use crate::LANES;

/// Eight f32 lanes.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C, align(32))]
pub struct F8(pub [f32; LANES]);

/// Eight i32 lanes (ticks, small integers).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C, align(32))]
pub struct I8(pub [i32; LANES]);

/// Eight lane masks: all ones (true) or all zeros (false) per lane, so a select is three
/// bitwise operations.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(C, align(32))]
pub struct M8(pub [u32; LANES]);

/// Applies `f` to each lane; the building block of every operation below.
#[inline(always)]
fn map<U: Copy + Default>(f: impl Fn(usize) -> U) -> [U; LANES] {
    let mut out = [U::default(); LANES];
    for l in 0..LANES {
        out[l] = f(l);
    }
    out
}

#[inline(always)]
fn mask_of(b: bool) -> u32 {
    (b as u32).wrapping_neg()
}

impl F8 {
    #[inline(always)]
    pub fn splat(x: f32) -> F8 {
        F8([x; LANES])
    }

    #[inline(always)]
    pub fn from_u8(x: &[u8; LANES]) -> F8 {
        F8(map::<f32>(|l| x[l] as f32))
    }

    #[inline(always)]
    pub fn lt(self, o: F8) -> M8 {
        M8(map::<u32>(|l| mask_of(self.0[l] < o.0[l])))
    }

    #[inline(always)]
    pub fn le(self, o: F8) -> M8 {
        M8(map::<u32>(|l| mask_of(self.0[l] <= o.0[l])))
    }

    #[inline(always)]
    pub fn gt(self, o: F8) -> M8 {
        o.lt(self)
    }

    #[inline(always)]
    pub fn ge(self, o: F8) -> M8 {
        o.le(self)
    }

    /// `if self < o { self } else { o }` per lane.
    #[inline(always)]
    pub fn min(self, o: F8) -> F8 {
        F8(map::<f32>(
            |l| if self.0[l] < o.0[l] { self.0[l] } else { o.0[l] },
        ))
    }

    /// `if self > o { self } else { o }` per lane.
    #[inline(always)]
    pub fn max(self, o: F8) -> F8 {
        F8(map::<f32>(
            |l| if self.0[l] > o.0[l] { self.0[l] } else { o.0[l] },
        ))
    }

    #[inline(always)]
    pub fn abs(self) -> F8 {
        F8(map::<f32>(|l| f32::from_bits(self.0[l].to_bits() & 0x7fff_ffff)))
    }

    #[inline(always)]
    pub fn sqrt(self) -> F8 {
        F8(map::<f32>(|l| self.0[l].sqrt()))
    }

    #[inline(always)]
    pub fn bits(self) -> M8 {
        M8(map::<u32>(|l| self.0[l].to_bits()))
    }

    /// The lanes' bits as integers (a bit cast, no conversion).
    #[inline(always)]
    pub fn bits_i32(self) -> I8 {
        I8(map::<i32>(|l| self.0[l].to_bits() as i32))
    }
}

impl I8 {
    #[inline(always)]
    pub fn splat(x: i32) -> I8 {
        I8([x; LANES])
    }

    #[inline(always)]
    pub fn lt(self, o: I8) -> M8 {
        M8(map::<u32>(|l| mask_of(self.0[l] < o.0[l])))
    }

    #[inline(always)]
    pub fn le(self, o: I8) -> M8 {
        M8(map::<u32>(|l| mask_of(self.0[l] <= o.0[l])))
    }

    #[inline(always)]
    pub fn and(self, o: i32) -> I8 {
        I8(map::<i32>(|l| self.0[l] & o))
    }

    #[inline(always)]
    pub fn plus(self, o: i32) -> I8 {
        I8(map::<i32>(|l| self.0[l].wrapping_add(o)))
    }

    #[inline(always)]
    pub fn to_f32(self) -> F8 {
        F8(map::<f32>(|l| self.0[l] as f32))
    }

    #[inline(always)]
    pub fn from_u8(x: &[u8; LANES]) -> I8 {
        I8(map::<i32>(|l| x[l] as i32))
    }

    #[inline(always)]
    pub fn eq(self, o: I8) -> M8 {
        M8(map::<u32>(|l| mask_of(self.0[l] == o.0[l])))
    }

    /// Lanes that are zero.
    #[inline(always)]
    pub fn eq_zero(self) -> M8 {
        M8(map::<u32>(|l| mask_of(self.0[l] == 0)))
    }

    /// Lanes that are non-zero.
    #[inline(always)]
    pub fn nonzero(self) -> M8 {
        M8(map::<u32>(|l| mask_of(self.0[l] != 0)))
    }
}

/// One lane's boolean as a chunk stores it: a lane mask, 0 or all ones, so that a slot's
/// eight load as an `M8` and store back with no conversion (`[bool; LANES]` took byte
/// shuffles one way and a per-lane extract and `setne` the other; storing masks made the
/// step 0.86x as long).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[repr(transparent)]
pub struct Flag(u32);

impl Flag {
    pub const FALSE: Flag = Flag(0);
    pub const TRUE: Flag = Flag(u32::MAX);

    #[inline(always)]
    pub const fn of(b: bool) -> Flag {
        Flag((b as u32).wrapping_neg())
    }

    #[inline(always)]
    pub const fn get(self) -> bool {
        self.0 != 0
    }
}

impl M8 {
    pub const FALSE: M8 = M8([0; LANES]);
    pub const TRUE: M8 = M8([u32::MAX; LANES]);

    #[inline(always)]
    pub fn from_flags(f: &[Flag; LANES]) -> M8 {
        M8(map::<u32>(|l| f[l].0))
    }

    /// The lanes as flags (a mask's lanes are 0 or all ones, so this is a copy).
    #[inline(always)]
    pub fn to_flags(self) -> [Flag; LANES] {
        map::<Flag>(|l| Flag(self.0[l]))
    }

    #[inline(always)]
    pub fn from_bools(b: &[bool; LANES]) -> M8 {
        M8(map::<u32>(|l| mask_of(b[l])))
    }

    #[inline(always)]
    pub fn to_bools(self) -> [bool; LANES] {
        map::<bool>(|l| self.0[l] != 0)
    }

    /// Lanes where `x[l] == v`.
    #[inline(always)]
    pub fn eq_u8(x: &[u8; LANES], v: u8) -> M8 {
        M8(map::<u32>(|l| mask_of(x[l] == v)))
    }

    /// Lanes where `a[l] == b[l]`.
    #[inline(always)]
    pub fn eq_u8s(a: &[u8; LANES], b: &[u8; LANES]) -> M8 {
        M8(map::<u32>(|l| mask_of(a[l] == b[l])))
    }

    /// Lanes where `x & bit != 0`.
    #[inline(always)]
    pub fn has_bit(x: &[u32; LANES], bit: u32) -> M8 {
        M8(map::<u32>(|l| mask_of(x[l] & bit != 0)))
    }

    /// -1 where set, 0 elsewhere (so subtracting it counts set lanes).
    #[inline(always)]
    pub fn to_i8(self) -> I8 {
        I8(map::<i32>(|l| self.0[l] as i32))
    }

    #[inline(always)]
    pub fn any(self) -> bool {
        self.0.iter().fold(0, |a, &m| a | m) != 0
    }

    #[inline(always)]
    pub fn and_not(self, o: M8) -> M8 {
        self & !o
    }

    /// `t` where the mask is set, `f` elsewhere.
    #[inline(always)]
    pub fn select(self, t: F8, f: F8) -> F8 {
        F8(map::<f32>(|l| {
            f32::from_bits((self.0[l] & t.0[l].to_bits()) | (!self.0[l] & f.0[l].to_bits()))
        }))
    }

    #[inline(always)]
    pub fn select_i(self, t: I8, f: I8) -> I8 {
        I8(map::<i32>(|l| {
            ((self.0[l] & t.0[l] as u32) | (!self.0[l] & f.0[l] as u32)) as i32
        }))
    }

    #[inline(always)]
    pub fn select_u(self, t: [u32; LANES], f: [u32; LANES]) -> [u32; LANES] {
        map::<u32>(|l| (self.0[l] & t[l]) | (!self.0[l] & f[l]))
    }

    /// `bit` where the mask is set, 0 elsewhere.
    #[inline(always)]
    pub fn bit(self, bit: u32) -> [u32; LANES] {
        map::<u32>(|l| self.0[l] & bit)
    }
}

macro_rules! binop {
    ($t:ident, $tr:ident, $f:ident, $op:tt, $e:ty) => {
        impl $tr for $t {
            type Output = $t;
            #[inline(always)]
            fn $f(self, o: $t) -> $t {
                $t(map::<$e>(|l| self.0[l] $op o.0[l]))
            }
        }
    };
}
binop!(F8, Add, add, +, f32);
binop!(F8, Sub, sub, -, f32);
binop!(F8, Mul, mul, *, f32);
binop!(F8, Div, div, /, f32);
binop!(M8, BitAnd, bitand, &, u32);
binop!(M8, BitOr, bitor, |, u32);

impl Add for I8 {
    type Output = I8;
    #[inline(always)]
    fn add(self, o: I8) -> I8 {
        I8(map::<i32>(|l| self.0[l].wrapping_add(o.0[l])))
    }
}

impl Sub for I8 {
    type Output = I8;
    #[inline(always)]
    fn sub(self, o: I8) -> I8 {
        I8(map::<i32>(|l| self.0[l].wrapping_sub(o.0[l])))
    }
}

impl Neg for F8 {
    type Output = F8;
    #[inline(always)]
    fn neg(self) -> F8 {
        F8(map::<f32>(|l| -self.0[l]))
    }
}

impl Not for M8 {
    type Output = M8;
    #[inline(always)]
    fn not(self) -> M8 {
        M8(map::<u32>(|l| !self.0[l]))
    }
}

/// Scalars on the right of an operator are splatted, so formulas read like the scalar code.
macro_rules! scalar_rhs {
    ($tr:ident, $f:ident) => {
        impl $tr<f32> for F8 {
            type Output = F8;
            #[inline(always)]
            fn $f(self, o: f32) -> F8 {
                $tr::$f(self, F8::splat(o))
            }
        }
        impl $tr<F8> for f32 {
            type Output = F8;
            #[inline(always)]
            fn $f(self, o: F8) -> F8 {
                $tr::$f(F8::splat(self), o)
            }
        }
    };
}
scalar_rhs!(Add, add);
scalar_rhs!(Sub, sub);
scalar_rhs!(Mul, mul);
scalar_rhs!(Div, div);
