//! The frame loop allocates nothing: run under the host run's guarded allocator in counting
//! mode, one frame step of the full detector must count zero allocations; a deliberate
//! allocation counts one.

use tod_core::detector::Models;
use tod_firmware_sim::firmware::m4_config;
use tod_firmware_sim::frame_loop::{frame_from_raw, FrameLoop};
use tod_firmware_sim::host::{self, GuardedAlloc, WallClock};
use tod_firmware_sim::message::MAX_MESSAGE_LEN;
use tod_firmware_sim::M4_FRAME;

#[global_allocator]
static ALLOC: GuardedAlloc = GuardedAlloc;

#[test]
fn one_frame_step_allocates_nothing() {
    host::set_abort(false);
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let raw = std::fs::read(root.join("firmware-sim/frames/m4-160x120.rgb")).unwrap();
    let data = std::fs::read(root.join("firmware-sim/models/m4-160x120.todm")).unwrap();
    let models = Models::from_bundle(&data).unwrap();
    let (w, h) = M4_FRAME;
    let frame = frame_from_raw(&raw, w, h).unwrap();
    let mut fl = FrameLoop::new(models, m4_config());
    let mut scratch = vec![0u8; fl.scratch_len()];
    let mut fb = vec![[0u8; 3]; w * h];
    let mut msg = [0u8; MAX_MESSAGE_LEN];
    let mut clock = WallClock::default();
    let before = host::violations();
    let log = host::armed(|| fl.step(frame, &mut scratch, &mut fb, &mut msg, &mut clock)).unwrap();
    assert_eq!(
        host::violations(),
        before,
        "allocations inside the frame loop"
    );
    // The M4 frame has detections, so the message and overlay paths with boxes ran.
    assert!(log.detections > 0, "{log:?}");
    assert_eq!(log.message_len, 12 + 14 * log.detections + 4);
    assert_eq!(log.stages.len(), 13);
    // Positive control: the guard does see an allocation.
    let b = host::armed(|| std::hint::black_box(Box::new(7u64)));
    assert_eq!(host::violations(), before + 1);
    drop(b);
}
