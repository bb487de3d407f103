"""Routers: jobs, workers, health and metrics."""
