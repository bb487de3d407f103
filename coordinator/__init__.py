"""FastAPI coordinator service."""
