// The paper's B3: 10 Hz, ±10 mm along z.
import "paper" as paper;
play(paper::b3());
