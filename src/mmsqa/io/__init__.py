"""Readers and writers for what a survey delivers: LAS/LAZ, SBET, SMRMSG, ASCII trajectories,
control and mounting calibration."""
