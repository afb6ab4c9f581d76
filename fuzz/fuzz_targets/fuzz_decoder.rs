//! cargo-fuzz target for the MAVLink wire layer: `fuzz/fuzz_targets/fuzz_decoder.rs`.
//!
//! `fuzz/Cargo.toml` (excluded from the workspace):
//!
//! ```toml
//! [package]
//! name = "policy-core-fuzz"
//! version = "0.0.0"
//! publish = false
//! edition = "2021"
//!
//! [package.metadata]
//! cargo-fuzz = true
//!
//! [dependencies]
//! libfuzzer-sys = "0.4"
//! policy-core = { path = "../policy-core" }
//!
//! [[bin]]
//! name = "fuzz_decoder"
//! path = "fuzz_targets/fuzz_decoder.rs"
//! test = false
//! doc = false
//! bench = false
//! ```
//!
//! Run with `cargo +nightly fuzz run fuzz_decoder`. Seed the corpus with real frames, e.g.
//! the `FRAMES.bin` that the pymavlink referee test writes, split per frame or whole.
//!
//! Properties checked on arbitrary input:
//! * nothing panics (the one-shot parser, the stream decoder fed in chunks and byte by byte);
//! * every accepted frame re-emits to bytes that parse to the same frame, bit for bit;
//! * an accepted frame that was already canonical (compat flags 0, payload exactly
//!   zero-truncated) re-emits to the very same bytes;
//! * the decoder's answer does not depend on how the input is chunked, and a valid frame at
//!   the start of the input is the decoder's first answer;
//! * the decoder never holds a whole frame's worth of unjudged bytes.
#![no_main]

use libfuzzer_sys::fuzz_target;
use policy_core::wire::{parse_frame, Decoder, Frame, FrameRepr, WireError, MAX_FRAME_LEN};

/// A decoder answer in a form that compares NaN payloads bitwise.
#[derive(Debug, PartialEq, Eq)]
enum Answer {
    Frame([u8; MAX_FRAME_LEN], usize),
    Error(WireError),
}

fn emit(repr: &FrameRepr) -> ([u8; MAX_FRAME_LEN], usize) {
    let mut buf = [0u8; MAX_FRAME_LEN];
    let n = repr
        .emit(&mut buf)
        .expect("a parsed frame always fits MAX_FRAME_LEN");
    assert_eq!(n, repr.buffer_len());
    (buf, n)
}

/// Re-emits an accepted frame and checks that it parses back to the same bits.
fn check_reemit(repr: &FrameRepr, original: Option<&[u8]>) -> Answer {
    let (buf, n) = emit(repr);
    let (again, m) = parse_frame(&buf[..n]).expect("a re-emitted frame parses");
    assert_eq!(m, n);
    let (buf2, n2) = emit(&again);
    assert_eq!(&buf[..n], &buf2[..n2], "re-emit is not stable");
    if let Some(original) = original {
        let frame = Frame::new_checked(original).expect("accepted frame is whole");
        let canonical =
            frame.compat_flags() == 0 && usize::from(frame.payload_len()) == repr.msg.payload_len();
        if canonical {
            assert_eq!(original, &buf[..n], "canonical frame re-emits differently");
        }
    }
    Answer::Frame(buf, n)
}

fn answers(results: impl Iterator<Item = Result<FrameRepr, WireError>>) -> Vec<Answer> {
    results
        .map(|r| match r {
            Ok(repr) => check_reemit(&repr, None),
            Err(e) => Answer::Error(e),
        })
        .collect()
}

fuzz_target!(|data: &[u8]| {
    // One-shot parser.
    let first = match parse_frame(data) {
        Ok((repr, n)) => {
            assert!(n <= data.len());
            Some(check_reemit(&repr, data.get(..n)))
        }
        Err(_) => None,
    };

    // Stream decoder over the whole input, then drained.
    let mut whole = Decoder::new();
    let mut all: Vec<_> = answers(whole.decode(data));
    assert!(whole.buffered() < MAX_FRAME_LEN);
    all.extend(answers(core::iter::from_fn(|| whole.poll())));

    if let Some(first) = first {
        assert_eq!(
            all.first(),
            Some(&first),
            "decoder missed the leading frame"
        );
    }

    // Chunk sizes taken from the input itself: same answers.
    let chunk = usize::from(data.first().copied().unwrap_or(1)).max(1);
    let mut chunked = Decoder::new();
    let mut got = Vec::new();
    for piece in data.chunks(chunk) {
        got.extend(answers(chunked.decode(piece)));
        assert!(chunked.buffered() < MAX_FRAME_LEN);
    }
    got.extend(answers(core::iter::from_fn(|| chunked.poll())));
    assert_eq!(got, all, "chunking changed the answers");

    // Byte by byte with push(): same answers.
    let mut bytewise = Decoder::new();
    let mut pushed = answers(data.iter().filter_map(|&b| bytewise.push(b)));
    pushed.extend(answers(core::iter::from_fn(|| bytewise.poll())));
    assert_eq!(pushed, all, "push() disagrees with decode()");
});
