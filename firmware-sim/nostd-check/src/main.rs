//! Links the core into a freestanding executable and exercises its public API so that the
//! linker has to keep it. Built, never run, by the test script.
#![no_std]
#![no_main]

use core::hint::black_box;
use core::panic::PanicInfo;
use tod_core::{ImageView, Rect};

#[panic_handler]
fn panic(_: &PanicInfo) -> ! {
    loop {}
}

/// Entry point in place of the C runtime's.
#[no_mangle]
pub extern "C" fn _start() -> ! {
    let pixels = black_box([7u8; 64]);
    let mut sum = 0u32;
    if let Ok(view) = ImageView::new(&pixels, 8, 8) {
        if let Ok(crop) = view.crop(Rect::new(2, 2, 4, 4)) {
            sum = crop.rows().flatten().map(|&p| u32::from(p)).sum();
        }
    }
    let (i, u) = Rect::new(0, 0, 4, 4).iou_ratio(&Rect::new(2, 2, 4, 4));
    black_box((sum, i, u));
    loop {}
}

/// The prebuilt `core` of hosted targets carries unwind tables that name this symbol even
/// under `panic = "abort"`; nothing ever unwinds here, so an empty definition satisfies the
/// linker. Bare-metal targets, whose `core` is built without unwinding, do not need it.
#[no_mangle]
pub extern "C" fn rust_eh_personality() {}
