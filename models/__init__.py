"""Physics and data: pure functions on SI floats/arrays. Never imports from planner/analytics/api."""
