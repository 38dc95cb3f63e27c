//! The frame loop on QEMU's mps2-an386 (Cortex-M4F): the embedded 160 x 120 camera frame
//! through the full detector with the 160 x 120 bundle (small edge forest, one layer),
//! twice; log and golden-hash lines over semihosting; exit status 0 on success, 1 on any
//! error or panic.
#![no_std]
#![no_main]

use core::fmt::{self, Write};
use core::panic::PanicInfo;
use cortex_m_rt::entry;
use tod_firmware_sim::firmware;
use tod_firmware_sim::frame_loop::frame_from_raw;
use tod_firmware_sim::pipeline::Clock;
use tod_firmware_sim::{M4_FRAME, M4_SCRATCH};

/// The bundle trained for this frame size (`firmware-sim/models/README.md`; 948 KB, fits
/// the board's 4 MiB code SSRAM).
static BUNDLE: &[u8] = include_bytes!("../../models/m4-160x120.todm");
/// The embedded camera frame: raw RGB, 160 x 120 (`docs/firmware.md`).
static FRAME: &[u8] = include_bytes!("../../frames/m4-160x120.rgb");

const W: usize = M4_FRAME.0;
const H: usize = M4_FRAME.1;

static mut SCRATCH_BUF: [u8; M4_SCRATCH] = [0; M4_SCRATCH];
static mut FRAMEBUFFER: [[u8; 3]; W * H] = [[0; 3]; W * H];

mod semihosting {
    //! ARM semihosting over `bkpt 0xab` (QEMU `-semihosting-config enable=on`).
    pub const SYS_OPEN: usize = 0x01;
    pub const SYS_WRITE: usize = 0x05;
    pub const SYS_CLOCK: usize = 0x10;
    pub const SYS_EXIT: usize = 0x18;

    /// One semihosting call.
    pub fn call(op: usize, arg: usize) -> usize {
        let r;
        // SAFETY: the semihosting ABI: r0 = operation, r1 = argument block; the debugger
        // (QEMU) services the breakpoint and returns in r0.
        unsafe {
            core::arch::asm!("bkpt #0xab", inout("r0") op => r, in("r1") arg, options(nostack));
        }
        r
    }

    /// Handle of the host's stdout (`:tt` opened for writing).
    pub fn stdout() -> usize {
        let name = b":tt\0";
        let block = [name.as_ptr() as usize, 4, 3];
        call(SYS_OPEN, block.as_ptr() as usize)
    }

    pub fn write(handle: usize, bytes: &[u8]) {
        let block = [handle, bytes.as_ptr() as usize, bytes.len()];
        call(SYS_WRITE, block.as_ptr() as usize);
    }

    /// Ends the run: 0x20026 (application exit) gives QEMU status 0, 0x20023 (run-time error) 1.
    pub fn exit(ok: bool) -> ! {
        call(SYS_EXIT, if ok { 0x20026 } else { 0x20023 });
        loop {}
    }
}

/// Line-buffered semihosting output.
struct Out {
    handle: usize,
    buf: [u8; 256],
    len: usize,
}

impl Out {
    fn flush(&mut self) {
        semihosting::write(self.handle, &self.buf[..self.len]);
        self.len = 0;
    }
}

impl Write for Out {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        for &b in s.as_bytes() {
            if self.len == self.buf.len() {
                self.flush();
            }
            self.buf[self.len] = b;
            self.len += 1;
            if b == b'\n' {
                self.flush();
            }
        }
        Ok(())
    }
}

/// Host wall time through semihosting SYS_CLOCK (centiseconds since start).
struct HostClock;

impl Clock for HostClock {
    fn now(&mut self) -> u64 {
        semihosting::call(semihosting::SYS_CLOCK, 0) as u64
    }
    fn ticks_per_second(&self) -> u64 {
        100
    }
}

#[entry]
fn main() -> ! {
    let mut out = Out {
        handle: semihosting::stdout(),
        buf: [0; 256],
        len: 0,
    };
    let _ = writeln!(out, "tod firmware-sim: thumbv7em-none-eabihf on mps2-an386");
    // SAFETY: the only references to the two statics, taken once before the loop.
    let (scratch, fb) = unsafe {
        (
            &mut *core::ptr::addr_of_mut!(SCRATCH_BUF),
            &mut *core::ptr::addr_of_mut!(FRAMEBUFFER),
        )
    };
    let result = frame_from_raw(FRAME, W, H)
        .map_err(firmware::RunError::from)
        .and_then(|frame| {
            firmware::run(
                BUNDLE,
                firmware::m4_config(),
                frame,
                2,
                scratch,
                fb,
                &mut out,
                &mut HostClock,
            )
        });
    match result {
        Ok(()) => semihosting::exit(true),
        Err(e) => {
            let _ = writeln!(out, "error: {e:?}");
            semihosting::exit(false)
        }
    }
}

#[panic_handler]
fn panic(info: &PanicInfo) -> ! {
    let mut out = Out {
        handle: semihosting::stdout(),
        buf: [0; 256],
        len: 0,
    };
    let _ = writeln!(out, "panic: {info}");
    semihosting::exit(false)
}
