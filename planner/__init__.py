"""Decisions: analytic laws, the autonomous procedure, NLP and convex planners -> Plan."""
