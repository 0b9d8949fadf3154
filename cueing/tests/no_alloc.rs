//! The functions marked `# Real-time` allocate nothing: decoding every
//! format and stepping the washout and the vestibular models, counted on
//! the test's own thread over thousands of steps.

use cueing::maneuver::{Maneuver, ManeuverRun};
use cueing::vestibular::{Canal, Otolith, PlatformMotion};
use cueing::{f1, forza, outsim, xplane, Adapter, ClassicalWashout, Tally, WashoutParams};
#[global_allocator]
static ALLOC: testkit::CountingAlloc = testkit::CountingAlloc;

#[test]
fn decoding_and_cueing_allocate_nothing() {
    let dt = 0.01;
    let mut car = ManeuverRun::new(Maneuver::Lap);
    let mut fz = forza::Forza::new(forza::ForzaFormat::Auto);
    let mut f1d = f1::F1::new();
    let mut os = outsim::OutSim::with_opts(0x1ff).unwrap();
    let mut xp = xplane::XPlane::new();
    let mut washout = ClassicalWashout::new(WashoutParams::default(), 100.0);
    let mut otolith = Otolith::new(Default::default(), dt);
    let mut canal = Canal::new(Default::default(), dt);
    let mut motion = PlatformMotion::new(dt);
    let mut tally = Tally::default();
    let mut fbuf = [0u8; forza::MOTORSPORT_LEN];
    let mut m = [0u8; f1::MOTION_LEN];
    let mut ex = [0u8; f1::MOTION_EX_24_LEN];
    let mut obuf = [0u8; 280];
    let mut xbuf = [0u8; xplane::REPLY_HEADER_LEN + 8 * xplane::DATAREFS.len()];
    let mut moved = 0.0;
    let ((), seen) = testkit::count_allocations(|| {
        for i in 0..5000u32 {
            let s = car.step(dt);
            let n = forza::encode(&s, forza::ForzaFormat::Horizon, &mut fbuf);
            let r = fz.decode(&fbuf[..n]);
            tally.count(&r);
            f1::encode_motion_ex(&s, 1, i, &mut ex);
            f1::encode_motion(&s, 1, i, &mut m);
            tally.count(&f1d.decode(&ex));
            tally.count(&f1d.decode(&m));
            let n = outsim::encode(&s, Some(0x1ff), &mut obuf);
            tally.count(&os.decode(&obuf[..n]));
            let n = xplane::encode(&s, &mut xbuf);
            tally.count(&xp.decode(&xbuf[..n]));
            tally.count(&fz.decode(&fbuf[..100]));
            let state = r.ok().flatten();
            let pose = washout.step(state.as_ref());
            moved += pose[3].abs();
            otolith.step(s.specific_force);
            canal.step(s.angular_velocity);
            motion.step(pose);
        }
    });
    assert_eq!(seen.count, 0, "allocations on the real-time path");
    assert_eq!(tally.motion, 4 * 5000);
    assert_eq!(tally.size, 5000);
    assert!(moved > 100.0, "the washout moved: {moved}");
}
