"""Tie planes: extraction per sensor and pass, correspondence across them, selection."""
