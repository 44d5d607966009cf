"""Closed-loop simulation, navigation (GPS + simplified Kalman navigator), comparisons and plots."""
