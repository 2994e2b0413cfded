"""Figures as pure functions from a frame to a plotly figure (units on every axis), one module per page."""
