"""Figures and statistics over run directories."""
