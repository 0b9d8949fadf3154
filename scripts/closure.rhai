// Poses computed on the fly: a closure gives the pose at each instant.
// A slow spiral in x–y with a breathing z, 12 s.
fn spiral(t) {
    let r = 2.0 * t;                 // mm, growing
    let w = 2.0 * PI() * 0.5;        // rad/s
    pose(r * cos(w * t) - r, r * sin(w * t), 5.0 * sin(w * t / 2.0), 0, 0, 0)
}
let m = motion(12, |t| spiral(t));
play(m.label("spiral"));
wait(1);
play(move_to(home(), 2));
