//! The frame loop allocates nothing: run under the host run's guarded allocator in counting
//! mode, one frame step must count zero allocations; a deliberate allocation counts one.

use tod_core::bundle::Bundle;
use tod_core::edge_forest::detect::EdgeConfig;
use tod_core::edge_forest::model::EdgeForestModel;
use tod_firmware_sim::frame_loop::{frame_from_raw, FrameLoop};
use tod_firmware_sim::host::{self, GuardedAlloc, WallClock};
use tod_firmware_sim::message::{MAX_MESSAGE_LEN, SYNTH_CAMERA};
use tod_firmware_sim::M4_FRAME;

#[global_allocator]
static ALLOC: GuardedAlloc = GuardedAlloc;

#[test]
fn one_frame_step_allocates_nothing() {
    host::set_abort(false);
    let root = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..");
    let raw = std::fs::read(root.join("firmware-sim/frames/m4-160x120.rgb")).unwrap();
    let data = std::fs::read(root.join("models/edges-bsds-small.todm")).unwrap();
    let bundle = Bundle::parse(&data).unwrap();
    let model = EdgeForestModel::from_bundle(&bundle).unwrap();
    let (w, h) = M4_FRAME;
    let frame = frame_from_raw(&raw, w, h).unwrap();
    let mut fl = FrameLoop::new(model, SYNTH_CAMERA);
    let mut scratch = vec![0u8; FrameLoop::scratch_len(&EdgeConfig::default(), w, h)];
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
    assert_eq!(log.message_len, 16);
    // Positive control: the guard does see an allocation.
    let b = host::armed(|| std::hint::black_box(Box::new(7u64)));
    assert_eq!(host::violations(), before + 1);
    drop(b);
}
