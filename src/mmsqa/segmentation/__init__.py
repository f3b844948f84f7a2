"""Section 3.2 of the paper: the laser-on intervals, and the trajectory split where its position RMS jumps."""
