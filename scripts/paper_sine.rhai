// The paper's B1: 6-DoF sine sequence, 32 s.
import "paper" as paper;
play(paper::b1());
