//! A layout change must fail here, not in another process.

use shm_schema::*;

#[test]
fn payload_sizes_and_alignment_are_pinned() {
    assert_eq!(
        std::mem::size_of::<ActRequest>(),
        40 + 4 * (MAX_OBS + MAX_TARGET)
    );
    assert_eq!(std::mem::align_of::<ActRequest>(), 8);
    assert_eq!(
        std::mem::size_of::<ActResponse>(),
        48 + 4 * (MAX_ACT + MAX_WAYPOINT)
    );
    assert_eq!(std::mem::align_of::<ActResponse>(), 8);
}

#[test]
fn requests_round_trip_and_refuse_oversized_inputs() {
    let r = ActRequest::new(3, 1, 9, true, &[1.0, 2.0, 3.0], &[0.5]).unwrap();
    assert_eq!(
        (r.slot, r.actor, r.seq, r.flags & RESET, r.protocol),
        (3, 1, 9, RESET, PROTOCOL_VERSION)
    );
    assert_eq!(r.obs(), &[1.0, 2.0, 3.0]);
    assert_eq!(r.target(), &[0.5]);
    assert!(ActRequest::new(0, 0, 0, false, &[0.0; MAX_OBS + 1], &[]).is_none());
    let mut corrupt = r;
    corrupt.obs_len = u32::MAX;
    assert_eq!(
        corrupt.obs().len(),
        MAX_OBS,
        "a corrupt length cannot overrun"
    );
}

/// The literal value each status has on the wire, which other processes (and older builds) read.
/// The match has no wildcard, so a new status does not compile until it is pinned here.
fn pinned_wire_value(s: Status) -> u32 {
    match s {
        Status::Ok => 0,
        Status::BadLength => 1,
        Status::NonFinite => 2,
        Status::UnknownSlot => 3,
        Status::ProtocolMismatch => 4,
        Status::Duplicate => 5,
        Status::UnknownActor => 6,
    }
}

#[test]
fn status_wire_values_are_pinned() {
    let all = [
        Status::Ok,
        Status::BadLength,
        Status::NonFinite,
        Status::UnknownSlot,
        Status::ProtocolMismatch,
        Status::Duplicate,
        Status::UnknownActor,
    ];
    for s in all {
        let v = pinned_wire_value(s);
        assert_eq!(s as u32, v, "{s:?} is renumbered");
        assert_eq!(
            ActResponse::status(s, 4, 1).status,
            v,
            "{s:?} in a response"
        );
    }
    // Every value reads back as the status pinned to it, and only 0..=6 are statuses.
    for v in (0..1024).chain([u32::MAX]) {
        match Status::from_u32(v) {
            Some(s) => assert_eq!(pinned_wire_value(s), v, "{v} reads back as {s:?}"),
            None => assert!(v > 6, "{v} reads back as no status"),
        }
    }
}
