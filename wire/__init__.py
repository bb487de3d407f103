"""The wire: every message that crosses Zenoh, every key expression, the statuses,
and the Zenoh configuration builder."""
