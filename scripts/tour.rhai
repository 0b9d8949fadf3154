// tour.rhai — a wave, the paper's B1, poses on the fly, a relative roll, a CSV trajectory
let heave = sine(#{ axis: "z", amplitude: 10, freq: 0.5, duration: 16 });
let roll  = sine(#{ axis: "roll", amplitude: 4, freq: 0.25, duration: 16 });
let yaw   = sine(#{ axis: "yaw", amplitude: 3, freq: 0.125, duration: 16 });
play((heave + roll + yaw).label("wave"));

import "paper" as paper;           // the paper's benchmarks, one call each
play(paper::b1());
play(motion(2.0, |t| pose(#{ z: 5 * t })));   // poses computed on the fly

// Primitives are absolute (a sine is about home); then_rel plays the next
// motion as offsets from where the last one ended: this roll is about z 15 mm.
let up = move_to(pose(#{ z: 15 }), 1);
play(up.then_rel(sine(#{ axis: "roll", amplitude: 5, freq: 1, duration: 3 })));

// Timed poses from a CSV file beside the script (columns by header name).
play(trajectory("nod.csv").label("nod"));
