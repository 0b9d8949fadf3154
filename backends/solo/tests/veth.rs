//! Real raw sockets: the fake board on one end of a veth pair in a network
//! namespace of this test's own, the client on the other; init, ack, arming,
//! a 100 ms pause held by the keep-alive, and a few hundred 1 kHz ticks on
//! the wall clock. Skipped (saying why)
//! when not root or without iproute2.

#![allow(clippy::needless_range_loop)]

use engine::backend::{Backend, BackendState, JointCommand};
use engine::robot::{RobotModel, NJ};
use solo::client::{SoloBackend, SoloOptions};
use solo::fake_board::{self, BoardConfig, BoardState, FakeBoard, JointModel};
use solo::link::RawSocket;
use solo::mapping::Offsets;
use solo::testnet::VethPair;
use solo::transport::{Clock, MonotonicClock};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

#[test]
fn fake_board_and_client_over_a_veth_pair() {
    let net = match VethPair::create("veth") {
        Ok(n) => n,
        Err(e) if e.is_missing_prerequisite() => {
            let _ =
                testkit::prerequisite("fake_board_and_client_over_a_veth_pair", Err(e.to_string()));
            return;
        }
        Err(e) => panic!("{e}"),
    };
    let m = RobotModel::default_model();
    let mut board_sock = RawSocket::open_in_netns(&net.board_iface, &net.netns).unwrap();
    let pc_sock = RawSocket::open_in_netns(&net.pc_iface, &net.netns).unwrap();
    assert!(board_sock.has_priority(), "root may set SO_PRIORITY 7");

    let mut c = BoardConfig::solo12(&m);
    c.alignment_ms = 100;
    c.indexes_known = true;
    let mut board = FakeBoard::new(c, Box::new(JointModel::new(&m, m.reference_home())));
    let offsets = Offsets {
        q_at_index: board.true_index_offsets().unwrap(),
    };
    let stop = Arc::new(AtomicBool::new(false));
    let stop2 = stop.clone();
    let board_thread = std::thread::spawn(move || {
        let r = fake_board::run(
            &mut board,
            &mut board_sock,
            &mut MonotonicClock::new(),
            &stop2,
        );
        (r, board.state(), board.stats())
    });

    let options = SoloOptions {
        offsets: Some(offsets),
        ..SoloOptions::default()
    };
    let mut solo = SoloBackend::with_transport(&m, pc_sock, MonotonicClock::new(), options);
    let result = (|| -> Result<BackendState, String> {
        solo.connect(1e-3).map_err(|e| e.to_string())?;
        assert_eq!(solo.drivers_answered(), 0x3f);
        solo.arm().map_err(|e| e.to_string())?;
        // The engine takes a while to start its threads: the backend's hold
        // thread keeps the board from timing out (20 ms) meanwhile.
        std::thread::sleep(std::time::Duration::from_millis(100));
        let home = m.reference_home();
        let cmd = JointCommand::track(home, [0.0; NJ], m.gains.kp, m.gains.kd, 12.0);
        let mut clock = MonotonicClock::new();
        let mut state = BackendState::default();
        let mut next = clock.now_us();
        for _ in 0..400 {
            next += 1000;
            let now = clock.now_us();
            if next > now {
                clock.sleep_us(next - now);
            }
            solo.read(&mut state).map_err(|f| f.to_string())?;
            solo.write(&cmd).map_err(|f| f.to_string())?;
        }
        Ok(state)
    })();
    stop.store(true, Ordering::SeqCst);
    let (board_result, board_state, board_stats) = board_thread.join().unwrap();
    board_result.unwrap();
    let state = result.unwrap();
    solo.disarm();
    assert_eq!(board_state, BoardState::Active);
    assert!(state.link.received > 300, "{:?}", state.link);
    assert!(board_stats.commands > 300, "{board_stats:?}");
    let home = m.reference_home();
    for j in 0..NJ {
        assert!(
            (state.q[j] - home[j]).abs() < 1e-3,
            "joint {j}: {}",
            state.q[j]
        );
    }
    eprintln!("veth link: {:?}", state.link);
    drop(net);
}
