//! The image as the flight controller of one UAV behind its serial line (feature
//! `uart-link`, command line `link=uart uav=U`): hardware-in-the-loop in miniature.
//!
//! The image sees nothing but bytes: it reads MAVLink from USART1 (STM32F405: PA9 TX, PA10 RX,
//! 115 200 baud from the 16 MHz HSI; QEMU `netduinoplus2` wires it to its first `-serial`),
//! keeps `policy_core::fleet::FleetView` of the fleet through `firmware_sim::remote`, and at
//! each turn the base station gives it answers with its grant and set-point on the same line
//! (`firmware_sim::remote::UavController`, the code the host's in-process controllers run).
//! A plant on the other side (`firmware_sim::plant`, `tests/tests/mcu_qemu.rs`) owns the world.
//!
//! At start it sends one `HEARTBEAT` (standby, on the ground) so the plant knows the line is
//! up, then serves turns until it is switched off. This module and `host` hold the image's
//! `unsafe`: register access to the RCC, GPIOA and USART1.
#![allow(unsafe_code)]

use firmware_sim::fc::FrameSink;
use firmware_sim::remote::UavController;
use policy_core::fleet::ViewConfig;
use policy_core::wire::FrameRepr;
use policy_core::EpisodeMode;

use crate::args::Settings;
use crate::fmt::report;

const RCC_AHB1ENR: usize = 0x4002_3830;
const RCC_APB2ENR: usize = 0x4002_3844;
const GPIOA_MODER: usize = 0x4002_0000;
const GPIOA_AFRH: usize = 0x4002_0024;
const USART1: usize = 0x4001_1000;
const SR: usize = 0x00;
const DR: usize = 0x04;
const BRR: usize = 0x08;
const CR1: usize = 0x0C;
const SR_RXNE: u32 = 1 << 5;
const SR_TXE: u32 = 1 << 7;
const CR1_UE: u32 = 1 << 13;
const CR1_TE: u32 = 1 << 3;
const CR1_RE: u32 = 1 << 2;

fn read(addr: usize) -> u32 {
    // SAFETY: `addr` is one of the memory-mapped registers above, aligned and always mapped
    // on the STM32F405 (QEMU maps the ones it does not model as ignored I/O).
    unsafe { core::ptr::read_volatile(addr as *const u32) }
}

fn write(addr: usize, value: u32) {
    // SAFETY: as in `read`.
    unsafe { core::ptr::write_volatile(addr as *mut u32, value) }
}

/// USART1, polled.
struct Uart;

impl Uart {
    /// Clocks GPIOA and USART1, puts PA9/PA10 on alternate function 7, 115 200 baud 8N1
    /// from the 16 MHz HSI (BRR 8.6875: mantissa 8, fraction 11), transmitter and receiver on.
    fn init() -> Uart {
        write(RCC_AHB1ENR, read(RCC_AHB1ENR) | 1);
        write(RCC_APB2ENR, read(RCC_APB2ENR) | 1 << 4);
        let moder = read(GPIOA_MODER) & !(0b1111 << 18);
        write(GPIOA_MODER, moder | 0b1010 << 18);
        let afrh = read(GPIOA_AFRH) & !(0xFF << 4);
        write(GPIOA_AFRH, afrh | 0x77 << 4);
        write(USART1 + BRR, 8 << 4 | 11);
        write(USART1 + CR1, CR1_UE | CR1_TE | CR1_RE);
        Uart
    }

    fn write_all(&mut self, bytes: &[u8]) {
        for &b in bytes {
            while read(USART1 + SR) & SR_TXE == 0 {}
            write(USART1 + DR, u32::from(b));
        }
    }

    fn read_byte(&mut self) -> u8 {
        while read(USART1 + SR) & SR_RXNE == 0 {}
        (read(USART1 + DR) & 0xFF) as u8
    }
}

impl FrameSink for Uart {
    fn frame(&mut self, _repr: &FrameRepr, bytes: &[u8]) {
        self.write_all(bytes);
    }
}

/// Serves UAV `s.uav`'s turns over USART1 with `policy` until switched off; false after
/// reporting an error at start.
pub fn run<P: policy_core::policy::Policy>(
    s: &Settings,
    dep: &policy_core::Deployment,
    policy: P,
) -> bool {
    let mut cfg = ViewConfig::new(s.uav);
    cfg.lambda = s.lambda as f32;
    let mode = EpisodeMode::Mission { slots: s.slots };
    let mut fc = match UavController::new(dep, mode, cfg, policy) {
        Ok(fc) => fc,
        Err(_) => {
            report!("ERROR link: invalid configuration for UAV {}", s.uav);
            return false;
        }
    };
    report!("LINK uart uav={} slots={}", s.uav, s.slots);
    let mut uart = Uart::init();
    // The hello: the controller's own heartbeat, in its own sequence.
    fc.announce(crate::deployment::SCENARIO_HASH, &mut uart);
    loop {
        let b = uart.read_byte();
        // A turn's window for the instruction counter: from the byte that completes it to
        // the answer sent (`slot_begin` restarts on every byte, `slot_end` closes a turn).
        crate::markers::slot_begin();
        if fc.on_bytes(&[b], &mut uart).is_some() {
            crate::markers::slot_end();
        }
    }
}
