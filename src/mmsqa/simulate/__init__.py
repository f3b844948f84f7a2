"""The mission simulator: an urban corridor, a vehicle with profile scanners, a recorded
trajectory with GNSS errors, control with survey noise, and the truth beside it."""
