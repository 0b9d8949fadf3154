// An identification run for `mpscript identify`: 2 s hold, 20 s multi-sine over all six axes, 1 s hold.
import "ident" as ident;
play(ident::excite(20));
