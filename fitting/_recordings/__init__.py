"""Recorded stick-slip series: the slip-event catalogue and its ensemble curves (numpy only)."""
