"""Figures and tables of the QA report."""
