// A gentle multi-axis wave: heave, a slow roll and a little yaw, 16 s.
let heave = sine(#{ axis: "z", amplitude: 10, freq: 0.5, duration: 16 });
let roll  = sine(#{ axis: "roll", amplitude: 4, freq: 0.25, duration: 16 });
let yaw   = sine(#{ axis: "yaw", amplitude: 3, freq: 0.125, duration: 16 });
play((heave + roll + yaw).label("wave"));
