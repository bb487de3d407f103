"""Islands: one island's life on Zenoh (runner), the local archipelago, the idle worker."""
