//! The kernels of the small cores: ARMv6-M (Cortex-M0/M0+: no DSP instructions, no
//! multiply-accumulate, sign-extending byte loads with a register offset only) and ARMv7-M
//! without DSP (Cortex-M3). Both take four weight rows per pass over the activations (each
//! activation is loaded once for four products; [`dot2_i8`] takes two, for a layer's last
//! pair), and four columns per loop iteration, so the loop's own branch costs a quarter per
//! column.
//!
//! - int8 on ARMv6-M (`asm_dot4_i8`): the row pointers sit at the end of the columns and one
//!   negative index counts up to zero (`LDRSB Rt, [Rn, Rm]`; the index's `ADDS` sets the
//!   flags the loop's `BNE` tests); the activation lives in `r7` and the four sums in `r8` to
//!   `r11` (`ADD` takes high registers), all saved and restored around the loop. 14
//!   instructions per column of four products: 3.6 per product with the branch. It needs
//!   seven low registers as operands (r0-r6), which LLVM gives while it keeps no base pointer
//!   in r6; a build that reserved r6 would fail to compile, not miscompute.
//! - int8 on ARMv7-M: post-indexed `LDRSB` for the activation and row 0, register offsets for
//!   rows 1 to 3, `MLA` into each sum: 9 instructions per column of four products, 2.4 per
//!   product with the loop's `SUBS`/`BNE`.
//! - 16x8 (and the odd last row of a layer): plain Rust over four columns per iteration.
//!
//! Integer sums are exact: every body gives the same value as the portable kernels (tests on
//! the host for the Rust bodies; the MCU images under QEMU against the host for the
//! assembly).

use super::Int8;

/// An activation code as the small cores' kernels read it (int8 or 16-bit).
pub(super) trait Act: Copy {
    /// The code, sign-extended.
    fn wide(self) -> i32;
}

impl Act for i8 {
    #[inline(always)]
    fn wide(self) -> i32 {
        i32::from(self)
    }
}

impl Act for i16 {
    #[inline(always)]
    fn wide(self) -> i32 {
        i32::from(self)
    }
}

#[inline(always)]
fn w(b: u8) -> i32 {
    i32::from(b.to_i8())
}

/// `sum_i w[i] * x[i]` over the common length (wrapping, exact for valid layers).
#[inline(always)]
#[cfg_attr(not(policy_core_small), allow(dead_code))]
pub(super) fn dot<W: Int8, A: Act>(wr: &[W], x: &[A]) -> i32 {
    let (mut wr, mut x) = (wr, x);
    let mut acc = 0i32;
    while let (Some((wb, wt)), Some((xb, xt))) =
        (wr.split_first_chunk::<4>(), x.split_first_chunk::<4>())
    {
        let [w0, w1, w2, w3] = *wb;
        let [x0, x1, x2, x3] = *xb;
        acc = acc
            .wrapping_add(i32::from(w0.to_i8()) * x0.wide())
            .wrapping_add(i32::from(w1.to_i8()) * x1.wide())
            .wrapping_add(i32::from(w2.to_i8()) * x2.wide())
            .wrapping_add(i32::from(w3.to_i8()) * x3.wide());
        (wr, x) = (wt, xt);
    }
    for (&a, &b) in wr.iter().zip(x) {
        acc = acc.wrapping_add(i32::from(a.to_i8()) * b.wide());
    }
    acc
}

/// The int8 [`dot2`]: the assembly loop over whole blocks of four columns after the first
/// `m % 4` columns in Rust (`m` the common length of both rows and `x`).
#[cfg(policy_core_small)]
#[inline(always)]
pub(super) fn dot2_i8(pair: &[u8], n: usize, x: &[i8]) -> (i32, i32) {
    let (r0, r1) = pair.split_at_checked(n).unwrap_or((pair, &[]));
    let m = r0.len().min(r1.len()).min(x.len());
    let head = m % 4;
    let (h0, t0) = r0.split_at_checked(head).unwrap_or((r0, &[]));
    let (h1, t1) = r1.split_at_checked(head).unwrap_or((r1, &[]));
    let (hx, tx) = x.split_at_checked(head).unwrap_or((x, &[]));
    let (mut a0, mut a1) = (0i32, 0i32);
    for ((&p, &q), &v) in h0.iter().zip(h1).zip(hx) {
        let v = i32::from(v);
        a0 = a0.wrapping_add(w(p) * v);
        a1 = a1.wrapping_add(w(q) * v);
    }
    let blocks = (m - head) / 4;
    if blocks == 0 || t0.len() < 4 * blocks || t1.len() < 4 * blocks || tx.len() < 4 * blocks {
        return (a0, a1);
    }
    let (s0, s1) = asm_dot2_i8(t0.as_ptr(), t1.as_ptr(), tx.as_ptr(), blocks);
    (a0.wrapping_add(s0), a1.wrapping_add(s1))
}

/// ARMv6-M: `blocks` blocks of four columns of the rows at `r0`, `r1` against `x`.
///
/// # Safety (internal)
///
/// The caller checked that `r0`, `r1` and `x` each hold at least `4 * blocks` bytes and
/// that `blocks > 0`.
#[cfg(policy_core_isa = "v6m")]
#[inline(always)]
fn asm_dot2_i8(r0: *const u8, r1: *const u8, x: *const i8, blocks: usize) -> (i32, i32) {
    let len = 4 * blocks;
    // The pointers one past the columns, and the index from -len up to 0. `wrapping_add`:
    // no pointer arithmetic is assumed in bounds by the compiler; the loads are.
    let (e0, e1, ex) = (
        r0.wrapping_add(len),
        r1.wrapping_add(len),
        x.wrapping_add(len),
    );
    let j = (len as isize).wrapping_neg();
    let (s0, s1): (i32, i32);
    macro_rules! column {
        () => {
            concat!(
                "ldrsb {x}, [{ex}, {j}]\n",
                "ldrsb {w}, [{e0}, {j}]\n",
                "muls {w}, {x}, {w}\n",
                "add r8, {w}\n",
                "ldrsb {w}, [{e1}, {j}]\n",
                "muls {w}, {x}, {w}\n",
                "add r10, {w}\n",
                "adds {j}, #1\n",
            )
        };
    }
    // SAFETY: the loads read `e - len .. e` of each of the three buffers, which the caller
    // checked; r8 and r10 are saved on the stack and restored before the block ends.
    unsafe {
        core::arch::asm!(
            "sub sp, #8",
            "mov {x}, r8",
            "str {x}, [sp]",
            "mov {x}, r10",
            "str {x}, [sp, #4]",
            "movs {x}, #0",
            "mov r8, {x}",
            "mov r10, {x}",
            "2:",
            column!(),
            column!(),
            column!(),
            column!(),
            "bne 2b",
            "mov {x}, r8",
            "mov {w}, r10",
            "ldr {j}, [sp]",
            "mov r8, {j}",
            "ldr {j}, [sp, #4]",
            "mov r10, {j}",
            "add sp, #8",
            e0 = in(reg) e0,
            e1 = in(reg) e1,
            ex = in(reg) ex,
            j = inout(reg) j => _,
            x = out(reg) s0,
            w = out(reg) s1,
            options(readonly),
        );
    }
    (s0, s1)
}

/// ARMv7-M: `blocks` blocks of four columns of the rows at `r0`, `r1` against `x`.
///
/// # Safety (internal)
///
/// As the ARMv6-M body: at least `4 * blocks` bytes in each buffer, `blocks > 0`.
#[cfg(policy_core_isa = "v7m")]
#[inline(always)]
fn asm_dot2_i8(r0: *const u8, r1: *const u8, x: *const i8, blocks: usize) -> (i32, i32) {
    let n = (r1 as usize).wrapping_sub(r0 as usize);
    let (mut s0, mut s1) = (0i32, 0i32);
    macro_rules! column {
        () => {
            concat!(
                "ldrsb {x}, [{xp}], #1\n",
                "ldrsb {w}, [{wp}, {n}]\n",
                "mla {a1}, {w}, {x}, {a1}\n",
                "ldrsb {w}, [{wp}], #1\n",
                "mla {a0}, {w}, {x}, {a0}\n",
            )
        };
    }
    // SAFETY: row 1 is `n` bytes after row 0 (both pointers come from the caller's slices,
    // `r1 = r0 + n` for the rows of one layer, and the wrapping offset reaches `r1` in any
    // case); the loads read `4 * blocks` bytes from `r0`, `r1` and `x`, which the caller
    // checked.
    unsafe {
        core::arch::asm!(
            "2:",
            column!(),
            column!(),
            column!(),
            column!(),
            "subs {k}, {k}, #1",
            "bne 2b",
            xp = inout(reg) x => _,
            wp = inout(reg) r0 => _,
            n = in(reg) n,
            k = inout(reg) blocks => _,
            a0 = inout(reg) s0,
            a1 = inout(reg) s1,
            x = out(reg) _,
            w = out(reg) _,
            options(readonly, nostack),
        );
    }
    (s0, s1)
}

/// int8: the dot products of the four consecutive weight rows of `quad`
/// (`quad[k n..(k + 1) n]`) with `x`, in one pass over `x`: the first `m % 4` columns in
/// Rust (`m` the common length), then blocks of four columns in assembly
/// ([`asm_dot4_i8`]). Rows or `x` shorter than `n` give the dot products over the common
/// length.
#[cfg(policy_core_small)]
#[inline(always)]
pub(super) fn dot4_i8(quad: &[u8], n: usize, x: &[i8]) -> [i32; 4] {
    let (r0, rest) = quad.split_at_checked(n).unwrap_or((quad, &[]));
    let (r1, rest) = rest.split_at_checked(n).unwrap_or((rest, &[]));
    let (r2, r3) = rest.split_at_checked(n).unwrap_or((rest, &[]));
    let m = r0
        .len()
        .min(r1.len())
        .min(r2.len())
        .min(r3.len())
        .min(x.len());
    let head = m % 4;
    let mut acc = [0i32; 4];
    for j in 0..head {
        if let (Some(&v), Some(&p0), Some(&p1), Some(&p2), Some(&p3)) =
            (x.get(j), r0.get(j), r1.get(j), r2.get(j), r3.get(j))
        {
            let v = i32::from(v);
            acc[0] = acc[0].wrapping_add(w(p0) * v);
            acc[1] = acc[1].wrapping_add(w(p1) * v);
            acc[2] = acc[2].wrapping_add(w(p2) * v);
            acc[3] = acc[3].wrapping_add(w(p3) * v);
        }
    }
    let blocks = (m - head) / 4;
    // The four rows are `n` bytes apart in `quad` (checked: row 3 ends inside it).
    if blocks == 0 || quad.len() < 3 * n + m {
        return acc;
    }
    let (Some(w0), Some(xs)) = (quad.get(head..), x.get(head..)) else {
        return acc;
    };
    asm_dot4_i8(w0.as_ptr(), n, xs.as_ptr(), blocks, acc)
}

/// ARMv7-M: `acc` plus `blocks` blocks of four columns of the four rows at `wp`, `wp + n`,
/// `wp + 2n`, `wp + 3n` against `xp`: per column one activation load, per row a load (rows 1 to 3 by
/// register offsets `n`, `2n`, `3n`) and an `MLA`, 9 instructions; 2.4 per product with the
/// loop's `SUBS`/`BNE`.
///
/// # Safety (internal)
///
/// The caller checked that `4 * blocks` bytes are readable at each row and at `xp`, and
/// that `blocks > 0`.
#[cfg(policy_core_isa = "v7m")]
#[inline(always)]
fn asm_dot4_i8(wp: *const u8, n: usize, xp: *const i8, blocks: usize, acc: [i32; 4]) -> [i32; 4] {
    let n3 = 3 * n;
    let [mut a0, mut a1, mut a2, mut a3] = acc;
    macro_rules! column {
        () => {
            concat!(
                "ldrsb {x}, [{xp}], #1\n",
                "ldrsb {w}, [{wp}, {n}]\n",
                "mla {a1}, {w}, {x}, {a1}\n",
                "ldrsb {w}, [{wp}, {n}, lsl #1]\n",
                "mla {a2}, {w}, {x}, {a2}\n",
                "ldrsb {w}, [{wp}, {n3}]\n",
                "mla {a3}, {w}, {x}, {a3}\n",
                "ldrsb {w}, [{wp}], #1\n",
                "mla {a0}, {w}, {x}, {a0}\n",
            )
        };
    }
    // SAFETY: the loads read `4 * blocks` bytes of each row and of `x`, which the caller
    // checked.
    unsafe {
        core::arch::asm!(
            "2:",
            column!(),
            column!(),
            column!(),
            column!(),
            "subs {k}, {k}, #1",
            "bne 2b",
            xp = inout(reg) xp => _,
            wp = inout(reg) wp => _,
            n = in(reg) n,
            n3 = in(reg) n3,
            k = inout(reg) blocks => _,
            a0 = inout(reg) a0,
            a1 = inout(reg) a1,
            a2 = inout(reg) a2,
            a3 = inout(reg) a3,
            x = out(reg) _,
            w = out(reg) _,
            options(readonly, nostack),
        );
    }
    [a0, a1, a2, a3]
}

/// ARMv6-M: `acc` plus `blocks` blocks of four columns of the four rows at `wp + k n`
/// against `xp`.
/// Thumb-1 loads and multiplies take low registers only, and inline assembly may name seven
/// of them (r0-r6; r7 is the frame pointer): the four row pointers, the activations' pointer,
/// the index and a temporary are operands, and the block saves and restores `r7` (the
/// activation) and the four sums' high registers `r8` to `r11` on the stack. The pointers sit one past the columns and the
/// index counts from `-4 blocks` up to 0, so its `ADDS` sets the flags of the loop's `BNE`.
/// Per column: one activation load, per row a load, a `MULS` and an `ADD`, and the index:
/// 14 instructions for four products, 3.6 per product with the branch.
///
/// # Safety (internal)
///
/// As the ARMv7-M body.
#[cfg(policy_core_isa = "v6m")]
#[inline(always)]
fn asm_dot4_i8(wp: *const u8, n: usize, xp: *const i8, blocks: usize, acc: [i32; 4]) -> [i32; 4] {
    let len = 4 * blocks;
    // One past each row's columns; `wrapping_add`: only the loads need to be in bounds.
    let e0 = wp.wrapping_add(len);
    let (e1, e2, e3) = (
        e0.wrapping_add(n),
        e0.wrapping_add(2 * n),
        e0.wrapping_add(3 * n),
    );
    let ex = xp.wrapping_add(len);
    let j = (len as isize).wrapping_neg();
    let (s0, s1, s2, s3): (i32, i32, i32, i32);
    macro_rules! column {
        () => {
            concat!(
                "ldrsb r7, [{ex}, {j}]\n",
                "ldrsb {w}, [{e0}, {j}]\n",
                "muls {w}, r7, {w}\n",
                "add r8, {w}\n",
                "ldrsb {w}, [{e1}, {j}]\n",
                "muls {w}, r7, {w}\n",
                "add r9, {w}\n",
                "ldrsb {w}, [{e2}, {j}]\n",
                "muls {w}, r7, {w}\n",
                "add r10, {w}\n",
                "ldrsb {w}, [{e3}, {j}]\n",
                "muls {w}, r7, {w}\n",
                "add r11, {w}\n",
                "adds {j}, #1\n",
            )
        };
    }
    // SAFETY: the loads read `e - len .. e` of each row and of `x`, which the caller checked.
    // r7 and r8 to r11 are saved on the stack first and restored last, through r7 and the
    // temporary `w` only (an output operand: no input lives in it). r7 is LLVM's frame
    // pointer: nothing reads it while the block runs, no interrupt handler is installed that
    // would, and it holds its value again when the block ends.
    unsafe {
        core::arch::asm!(
            "push {{r7}}",
            "mov {w}, r8",
            "mov r7, r9",
            "push {{{w}, r7}}",
            "mov {w}, r10",
            "mov r7, r11",
            "push {{{w}, r7}}",
            "movs r7, #0",
            "mov r8, r7",
            "mov r9, r7",
            "mov r10, r7",
            "mov r11, r7",
            "2:",
            column!(),
            column!(),
            column!(),
            column!(),
            "bne 2b",
            "mov {j}, r8",
            "mov {ex}, r9",
            "mov {e0}, r10",
            "mov {e1}, r11",
            "pop {{{w}, r7}}",
            "mov r10, {w}",
            "mov r11, r7",
            "pop {{{w}, r7}}",
            "mov r8, {w}",
            "mov r9, r7",
            "pop {{r7}}",
            e0 = inout(reg) e0 => s2,
            e1 = inout(reg) e1 => s3,
            e2 = in(reg) e2,
            e3 = in(reg) e3,
            ex = inout(reg) ex => s1,
            j = inout(reg) j => s0,
            w = out(reg) _,
            options(readonly),
        );
    }
    [
        acc[0].wrapping_add(s0),
        acc[1].wrapping_add(s1),
        acc[2].wrapping_add(s2),
        acc[3].wrapping_add(s3),
    ]
}

/// The dot products of the two consecutive weight rows `pair[..n]` and `pair[n..2n]` with
/// `x`, in one pass over `x`; rows or `x` shorter than `n` give the dot products over the
/// common length of all three.
#[inline(always)]
#[cfg_attr(not(policy_core_small), allow(dead_code))]
pub(super) fn dot2<A: Act>(pair: &[u8], n: usize, x: &[A]) -> (i32, i32) {
    let (r0, r1) = pair.split_at_checked(n).unwrap_or((pair, &[]));
    let (mut r0, mut r1, mut x) = (r0, r1, x);
    let (mut a0, mut a1) = (0i32, 0i32);
    while let (Some((b0, t0)), Some((b1, t1)), Some((xb, xt))) = (
        r0.split_first_chunk::<4>(),
        r1.split_first_chunk::<4>(),
        x.split_first_chunk::<4>(),
    ) {
        let [x0, x1, x2, x3] = [xb[0].wide(), xb[1].wide(), xb[2].wide(), xb[3].wide()];
        a0 = a0
            .wrapping_add(w(b0[0]) * x0)
            .wrapping_add(w(b0[1]) * x1)
            .wrapping_add(w(b0[2]) * x2)
            .wrapping_add(w(b0[3]) * x3);
        a1 = a1
            .wrapping_add(w(b1[0]) * x0)
            .wrapping_add(w(b1[1]) * x1)
            .wrapping_add(w(b1[2]) * x2)
            .wrapping_add(w(b1[3]) * x3);
        (r0, r1, x) = (t0, t1, xt);
    }
    for ((&p, &q), &v) in r0.iter().zip(r1).zip(x) {
        let v = v.wide();
        a0 = a0.wrapping_add(w(p) * v);
        a1 = a1.wrapping_add(w(q) * v);
    }
    (a0, a1)
}
