// The paper's B2: circle and wobble at 2 Hz, 20 rounds.
import "paper" as paper;
play(paper::b2());
