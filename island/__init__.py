"""Worker process that evolves one island of a job (see island/README in later issues)."""
