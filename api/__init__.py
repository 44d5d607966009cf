"""HTTP (FastAPI), command line and persistence. Thin: validates, calls planner/analytics, stores."""
