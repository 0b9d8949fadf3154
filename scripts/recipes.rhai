// Recipes from stdlib: a figure-eight, a gain-tuning step, and a tilt about a point.
import "shapes" as shapes;
import "tuning" as tuning;

play(shapes::figure_eight(40, 2, 3).label("eight"));
wait(0.5);
play(tuning::step_response("z", 5, 1));
let tilt = sine(#{ axis: "pitch", amplitude: 5, freq: 0.5, duration: 6 }).about([0, 0, 80]);
play(tilt.label("tilt-about-top"));
play(shapes::rounded_square(30, 1));
