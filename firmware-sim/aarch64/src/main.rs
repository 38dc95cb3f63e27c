//! The frame loop on QEMU's virt board (Cortex-A72, EL1, MMU off): a procedural 2048 x 1024
//! camera frame through the full detector with the 2048 x 1024 bundle (small edge forest,
//! four layers), once; log and golden-hash lines over semihosting; exit status 0 on success,
//! 1 on any error or panic.
#![no_std]
#![no_main]

use core::fmt::{self, Write};
use core::panic::PanicInfo;
use tod_firmware_sim::core_crate::ImageView;
use tod_firmware_sim::firmware;
use tod_firmware_sim::pipeline::Clock;
use tod_firmware_sim::{scene, AARCH64_SCRATCH, DEFAULT_FRAME, SCENE_SEED};

/// The shipped default bundle (`models/tod-default.todm`, 2048 x 1024, small edge forest).
static BUNDLE: &[u8] = include_bytes!("../../../models/tod-default.todm");

const W: usize = DEFAULT_FRAME.0 as usize;
const H: usize = DEFAULT_FRAME.1 as usize;

static mut SCRATCH_BUF: [u8; AARCH64_SCRATCH] = [0; AARCH64_SCRATCH];
static mut CAMERA: [[u8; 3]; W * H] = [[0; 3]; W * H];
static mut FRAMEBUFFER: [[u8; 3]; W * H] = [[0; 3]; W * H];

// Reset: stack, FP/SIMD on (CPACR_EL1.FPEN), .bss zeroed, then Rust.
core::arch::global_asm!(
    ".section .text.boot, \"ax\"",
    ".global _start",
    "_start:",
    "  ldr x0, =__stack_top",
    "  mov sp, x0",
    "  mov x0, #(3 << 20)",
    "  msr cpacr_el1, x0",
    "  isb",
    "  ldr x0, =__bss_start",
    "  ldr x1, =__bss_end",
    "1: cmp x0, x1",
    "  b.hs 2f",
    "  str xzr, [x0], #8",
    "  b 1b",
    "2: bl rust_main",
    "3: wfe",
    "  b 3b",
);

mod semihosting {
    //! ARM semihosting over `hlt 0xf000` (AArch64; QEMU `-semihosting-config enable=on`).
    pub const SYS_OPEN: usize = 0x01;
    pub const SYS_WRITE: usize = 0x05;
    pub const SYS_EXIT: usize = 0x18;

    pub fn call(op: usize, arg: usize) -> usize {
        let r;
        // SAFETY: the semihosting ABI: w0 = operation, x1 = argument block; QEMU services
        // the halt instruction and returns in x0.
        unsafe {
            core::arch::asm!("hlt #0xf000", inout("x0") op => r, in("x1") arg, options(nostack));
        }
        r
    }

    pub fn stdout() -> usize {
        let name = b":tt\0";
        let block = [name.as_ptr() as usize, 4, 3];
        call(SYS_OPEN, block.as_ptr() as usize)
    }

    pub fn write(handle: usize, bytes: &[u8]) {
        let block = [handle, bytes.as_ptr() as usize, bytes.len()];
        call(SYS_WRITE, block.as_ptr() as usize);
    }

    /// Ends the run: application exit (status 0) or run-time error (status 1).
    pub fn exit(ok: bool) -> ! {
        let block = [if ok { 0x20026 } else { 0x20023 }, 0usize];
        call(SYS_EXIT, block.as_ptr() as usize);
        loop {}
    }
}

struct Out {
    handle: usize,
    buf: [u8; 256],
    len: usize,
}

impl Out {
    fn new() -> Self {
        Self {
            handle: semihosting::stdout(),
            buf: [0; 256],
            len: 0,
        }
    }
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

/// The generic timer's virtual count (QEMU: driven by host time).
struct GenericTimer;

impl Clock for GenericTimer {
    fn now(&mut self) -> u64 {
        let t: u64;
        // SAFETY: reading CNTVCT_EL0 has no side effects and is allowed at EL1.
        unsafe { core::arch::asm!("isb", "mrs {}, cntvct_el0", out(reg) t, options(nostack)) };
        t
    }
    fn ticks_per_second(&self) -> u64 {
        let f: u64;
        // SAFETY: reading CNTFRQ_EL0 has no side effects.
        unsafe { core::arch::asm!("mrs {}, cntfrq_el0", out(reg) f, options(nostack)) };
        f
    }
}

#[no_mangle]
extern "C" fn rust_main() -> ! {
    let mut out = Out::new();
    let _ = writeln!(out, "tod firmware-sim: aarch64-unknown-none on virt (cortex-a72)");
    // SAFETY: the only references to the statics, taken once before the loop.
    let (scratch, camera, fb) = unsafe {
        (
            &mut *core::ptr::addr_of_mut!(SCRATCH_BUF),
            &mut *core::ptr::addr_of_mut!(CAMERA),
            &mut *core::ptr::addr_of_mut!(FRAMEBUFFER),
        )
    };
    scene::draw(W, H, SCENE_SEED, camera);
    let result = ImageView::new(&camera[..], W, H)
        .map_err(firmware::RunError::from)
        .and_then(|frame| {
            firmware::run(
                BUNDLE,
                firmware::aarch64_config(),
                frame,
                1,
                scratch,
                fb,
                &mut out,
                &mut GenericTimer,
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
    let _ = writeln!(Out::new(), "panic: {info}");
    semihosting::exit(false)
}
