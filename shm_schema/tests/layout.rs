//! A layout change must fail here, not in another process.

use shm_schema::*;

#[test]
fn payload_sizes_and_alignment_are_pinned() {
    assert_eq!(std::mem::size_of::<ActRequest>(), 40 + 4 * (MAX_OBS + MAX_TARGET));
    assert_eq!(std::mem::align_of::<ActRequest>(), 8);
    assert_eq!(std::mem::size_of::<ActResponse>(), 48 + 4 * (MAX_ACT + MAX_WAYPOINT));
    assert_eq!(std::mem::align_of::<ActResponse>(), 8);
}

#[test]
fn requests_round_trip_and_refuse_oversized_inputs() {
    let r = ActRequest::new(3, 1, 9, true, &[1.0, 2.0, 3.0], &[0.5]).unwrap();
    assert_eq!((r.slot, r.actor, r.seq, r.flags & RESET, r.protocol), (3, 1, 9, RESET, PROTOCOL_VERSION));
    assert_eq!(r.obs(), &[1.0, 2.0, 3.0]);
    assert_eq!(r.target(), &[0.5]);
    assert!(ActRequest::new(0, 0, 0, false, &[0.0; MAX_OBS + 1], &[]).is_none());
    let mut corrupt = r;
    corrupt.obs_len = u32::MAX;
    assert_eq!(corrupt.obs().len(), MAX_OBS, "a corrupt length cannot overrun");
}

#[test]
fn statuses_round_trip() {
    for s in [Status::Ok, Status::BadLength, Status::NonFinite, Status::UnknownSlot, Status::ProtocolMismatch, Status::Duplicate, Status::UnknownActor] {
        assert_eq!(Status::from_u32(s as u32), Some(s));
        assert_eq!(ActResponse::status(s, 4, 1).status, s as u32);
    }
    assert_eq!(Status::from_u32(99), None);
}
