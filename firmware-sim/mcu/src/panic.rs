//! Panic handlers.
//!
//! Release builds are **panic-never**: the handler calls a function that does not exist, so
//! the image links only if the optimiser proved every panic unreachable. A reachable panic
//! anywhere in the image (the decision path included) fails the build with
//! `undefined symbol: mcu_panic_is_reachable` — that is the check, not a bug to silence.
//! To find the culprit, build with `--features panic-report` (the normal handler below) and
//! look for `core::panicking` callers with `arm-none-eabi-nm -C` / `objdump -d`
//! (`tools/mcu-footprint.sh` documents the commands).
//!
//! Debug builds, and release builds with the feature `panic-report`, report the panic over
//! semihosting and exit with status 1.

#[cfg(all(not(debug_assertions), not(feature = "panic-report")))]
#[panic_handler]
fn panic(_info: &core::panic::PanicInfo<'_>) -> ! {
    extern "C" {
        /// Deliberately undefined: see the module docs.
        fn mcu_panic_is_reachable() -> !;
    }
    #[allow(unsafe_code)]
    // SAFETY: never executed; the symbol does not exist, so an image in which this call is
    // reachable does not link.
    unsafe {
        mcu_panic_is_reachable()
    }
}

#[cfg(any(debug_assertions, feature = "panic-report"))]
#[panic_handler]
fn panic(info: &core::panic::PanicInfo<'_>) -> ! {
    match info.location() {
        Some(l) => crate::fmt::report!("PANIC at {}:{}", crate::fmt::Text(l.file()), l.line()),
        None => crate::fmt::report!("PANIC"),
    }
    crate::host::exit(false)
}
