"""Live web dashboard served by the coordinator."""
